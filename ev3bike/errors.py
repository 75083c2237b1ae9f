"""Errors a user can cause and fix (Python 3.5: imported on the brick too)."""


class UserError(Exception):
    """Bad input from the user: a file, a key, a value. The message names it."""


class ConfigError(UserError, ValueError):
    """A parameters, gains or model file that is malformed: the message starts with the key."""

    def __init__(self, key, problem, source=None):
        self.key = key
        self.problem = problem
        self.source = source
        where = "%s: " % source if source else ""
        UserError.__init__(self, "%s%s: %s" % (where, key, problem))
