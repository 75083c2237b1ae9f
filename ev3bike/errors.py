"""Errors a user can cause and fix (Python 3.5: imported on the brick too)."""

#: An error line longer than this is cut: a value quoted from a hostile file can be huge.
MAX_LINE = 400
#: ... and a key name in it longer than this.
MAX_KEY = 120


def one_line(text, limit=MAX_LINE):
    """``text`` as one line (newlines and tabs become spaces), at most ``limit`` characters."""
    text = " ".join(str(text).split())
    if len(text) > limit:
        text = text[:limit - 5] + " ..."
    return text


class UserError(Exception):
    """Bad input from the user: a file, a key, a value. The message names it."""

    def __str__(self):
        return one_line(Exception.__str__(self))


class ConfigError(UserError, ValueError):
    """A parameters, gains or model file that is malformed: the message starts with the key."""

    def __init__(self, key, problem, source=None):
        self.key = key
        self.problem = problem
        self.source = source
        where = "%s: " % source if source else ""
        shown = one_line(key, MAX_KEY)      # a key quoted from a hostile file can be huge too
        UserError.__init__(self, "%s%s: %s" % (where, shown, problem))
