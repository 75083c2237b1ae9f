"""A stand-in for the brick's buttons device that a test can press (PC only).

On the brick the buttons are the input device
``/dev/input/by-path/platform-gpio_keys-event``; a press is a
``struct input_event`` (:data:`ev3bike.onboard.buttons.EVENT`) with type
``EV_KEY``, value 1, then a release with value 0. Here it is a FIFO the
program opens with ``--buttons PATH``; :meth:`FakeButtons.press` writes the
press and the release as the kernel's input layer would deliver them.

What a FIFO cannot do: ``EVIOCGRAB`` on it fails with ``ENOTTY`` (the program
then reads the buttons without taking them, as on a device another program
holds), and two readers would share its events instead of each getting all
of them. The grab itself is checked with ``strace`` on a real process
(``tests/onboard/test_onboard_buttons.py``).
"""
import os

from ev3bike.onboard.buttons import KEY_BACKSPACE, KEY_ENTER, press_event

BACK = KEY_BACKSPACE
CENTRE = KEY_ENTER


class FakeButtons(object):
    """A FIFO at ``path`` standing for the buttons device; opened read-write so it never reads end of file."""

    def __init__(self, path):
        self.path = path
        os.mkfifo(path)
        # Read-write: the FIFO always has a writer (this one), so a reader never sees end of file,
        # as an input device never does; and opening it does not wait for a reader.
        self._fd = os.open(path, os.O_RDWR | os.O_NONBLOCK)

    def press(self, code=CENTRE):
        """One press and release of the button ``code`` (``BACK`` 14, ``CENTRE`` 28)."""
        os.write(self._fd, press_event(code, 1) + press_event(code, 0))

    def close(self):
        if self._fd is not None:
            os.close(self._fd)
            self._fd = None
