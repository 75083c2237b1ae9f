"""The brick's buttons, taken for the program while it runs (Python 3.5, standard library only).

Facts from the ev3dev sources that shape this module:

* The buttons are one Linux input device,
  ``/dev/input/by-path/platform-gpio_keys-event`` on ev3dev-stretch
  (python-ev3dev2 ``ev3dev2/_platform/ev3.py``, ``BUTTONS_FILENAME``); each
  press is a ``struct input_event`` (``llHHi``: a timeval, type, code, value)
  with type ``EV_KEY``, value 1 on press, 0 on release. Back is
  ``KEY_BACKSPACE`` (14), the centre button ``KEY_ENTER`` (28).
* Every process that reads the device gets every event: Brickman's file
  browser acts on a press while a program started over ssh waits for one
  (and can start a second program on the same motors), and brickrun
  (``src/brickrun.vala``, ``watch_stop_button``) reads it for its stop button,
  key 14, on which it sends SIGKILL to the program's process group and then
  writes ``reset`` to every tacho motor (``stop_motors``): the kickstand and
  steer go limp mid-ride. ``EVIOCGRAB`` (``linux/input.h``: ``_IOW('E', 0x90,
  int)``) gives one open file all the events until it is released or closed:
  while this program holds it, neither Brickman nor brickrun sees a press, and
  Back becomes the program's own clean stop (:class:`ButtonWatch`).
* brickrun attaches the program's stdin to the brick's console unless run with
  ``-r`` (``doc/brickrun.rst``), so a press can also arrive as a key on stdin:
  :func:`drain` empties both sources after a go and after a ride.

The grab is released on every exit path: :meth:`Buttons.close` in the
program's ``finally``; a killed process's files are closed by the kernel,
which releases the grab with them.
"""
import fcntl
import os
import select
import struct
import threading

#: The brick's buttons (ev3dev-stretch).
BUTTONS_EVENT = "/dev/input/by-path/platform-gpio_keys-event"
EV_KEY = 1
KEY_BACKSPACE = 14      # Back
KEY_ENTER = 28          # centre
#: struct input_event: struct timeval (two C longs), __u16 type, __u16 code, __s32 value.
EVENT = struct.Struct("llHHi")
#: _IOW('E', 0x90, int): direction write (1 << 30), size 4 (<< 16), type 'E' (<< 8), number 0x90.
EVIOCGRAB = (1 << 30) | (4 << 16) | (ord("E") << 8) | 0x90


def key_presses(data):
    """The key codes pressed (value 1) in a buffer of whole input events."""
    codes = []
    for i in range(0, len(data) - EVENT.size + 1, EVENT.size):
        _, _, kind, code, value = EVENT.unpack_from(data, i)
        if kind == EV_KEY and value == 1:
            codes.append(code)
    return codes


def press_event(code, value=1):
    """The bytes of one key event (for a stand-in device a test presses)."""
    return EVENT.pack(0, 0, EV_KEY, code, value)


class Buttons(object):
    """The buttons device, opened non-blocking and grabbed.

    ``grabbed`` says whether ``EVIOCGRAB`` succeeded; ``grab_error`` why not
    (``EBUSY``: another program holds them; ``ENOTTY``: not an input device,
    such as a test's stand-in). Without the grab the program still reads the
    buttons, as other readers do.
    """

    def __init__(self, path=BUTTONS_EVENT):
        self.path = path
        self.fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK)
        self.grabbed = False
        self.grab_error = None
        #: True once a read found end of file (a stand-in FIFO with no writer; an input device never does).
        self.eof = False
        try:
            fcntl.ioctl(self.fd, EVIOCGRAB, 1)
            self.grabbed = True
        except OSError as exc:
            self.grab_error = exc.strerror or str(exc)

    @classmethod
    def open(cls, path=BUTTONS_EVENT):
        """The device at ``path``, or None when it cannot be opened (not a brick)."""
        try:
            return cls(path)
        except OSError:
            return None

    def read_presses(self):
        """Key codes pressed since the last read (never blocks)."""
        codes = []
        while True:
            try:
                data = os.read(self.fd, EVENT.size * 16)
            except (BlockingIOError, InterruptedError):
                return codes
            except OSError:
                return codes
            if not data:
                self.eof = True
                return codes
            codes.extend(key_presses(data))

    def close(self):
        """Release the grab and close; safe to call twice."""
        if self.fd is None:
            return
        # Released whether or not the grab was seen to succeed: harmless when it was not held.
        try:
            fcntl.ioctl(self.fd, EVIOCGRAB, 0)
        except OSError:
            pass
        self.grabbed = False
        try:
            os.close(self.fd)
        except OSError:
            pass
        self.fd = None


def drain(stdin, buttons):
    """Forget what is pending on both sources: presses queued on the device, keys typed on a terminal.

    Only a terminal's input is flushed (``tcflush``): piped input is a script,
    and each of its lines is meant.
    """
    if buttons is not None:
        buttons.read_presses()
    if stdin is None:
        return
    try:
        fd = stdin.fileno()
        if os.isatty(fd):
            import termios
            termios.tcflush(fd, termios.TCIFLUSH)
    except (AttributeError, ValueError, OSError):
        pass


class ButtonWatch(object):
    """During a ride: Back asks the ride to stop (``request.reason = "back"``); other presses are dropped.

    A thread blocked in ``select`` on the device and a wake-up pipe: nothing
    is added to the 100 Hz tick (no system call, no Python call), and the
    ride's existing stop request carries the press.
    """

    def __init__(self, buttons, request):
        self.buttons = buttons
        self.request = request
        self._wake_r, self._wake_w = os.pipe()
        self._thread = threading.Thread(target=self._run, name="ev3bike-buttons")
        self._thread.daemon = True
        self._thread.start()

    def _run(self):
        fds = [self.buttons.fd, self._wake_r]
        while True:
            try:
                ready, _, _ = select.select(fds, [], [])
            except (OSError, ValueError):
                return
            if self._wake_r in ready:
                return
            if KEY_BACKSPACE in self.buttons.read_presses() and self.request.reason is None:
                self.request.reason = "back"
            if self.buttons.eof:
                fds = [self._wake_r]

    def stop(self):
        """End the thread (the presses it dropped stay dropped)."""
        try:
            os.write(self._wake_w, b"x")
        except OSError:
            pass
        self._thread.join(5.0)
        for fd in (self._wake_r, self._wake_w):
            try:
                os.close(fd)
            except OSError:
                pass
