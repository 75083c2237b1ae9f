"""The progress bar draws on a terminal and stays silent when the output is piped."""
import io

from ev3bike.progress import Progress


class Terminal(io.StringIO):
    def isatty(self):
        return True


def test_a_bar_on_a_terminal():
    out = Terminal()
    bar = Progress(4, "diagnose", stream=out)
    for name in ("deadzone", "gain", "lag", "delay"):
        bar(name)
    bar.done()
    text = out.getvalue()
    assert "\rdiagnose [" in text and "3/4 delay" in text and "0/4 deadzone" in text
    assert text.endswith("\r")            # the line cleared for the command's own output


def test_nothing_when_piped():
    out = io.StringIO()                   # not a terminal: a pipe, a file
    bar = Progress(4, "diagnose", stream=out)
    bar("deadzone")
    bar.done()
    assert out.getvalue() == ""
