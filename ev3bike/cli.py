"""The ``ev3bike`` command on the PC.

Each area of the package registers its own subcommands: a module listed in
``COMMAND_MODULES`` defines ``register(subparsers)``, which adds its parsers and
sets ``func`` on them. ``func(args)`` returns the exit status.

Bad input never shows a traceback: errors of type :class:`ev3bike.errors.UserError`
(and ``ValueError`` raised while reading a user's file) become one line on stderr
and exit status 2.
"""
import argparse
import importlib
import os
import sys

from ev3bike import __version__
from ev3bike.errors import UserError

# One line per area; an area adds its line when its commands exist.
COMMAND_MODULES = [
    "ev3bike.physics.cli",
    "ev3bike.design.cli",
    "ev3bike.view.cli",
    "ev3bike.lab.cli",
    "ev3bike.telemetry.cli",
]


def build_parser():
    parser = argparse.ArgumentParser(
        prog="ev3bike",
        description="Model, design, simulate and study the self-balancing LEGO EV3 bike.",
    )
    parser.add_argument("--version", action="version", version="ev3bike " + __version__)
    subparsers = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMAND_MODULES:
        importlib.import_module(name).register(subparsers)
    for p in all_parsers(parser):
        # an abbreviation (--effect for --effects) is refused, not silently taken for another option
        p.allow_abbrev = False
    return parser


def all_parsers(parser):
    """``parser`` and every subcommand's parser under it, depth first."""
    out = [parser]
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for sub in dict.fromkeys(action.choices.values()):
                out += all_parsers(sub)
    return out


def main(argv=None):
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    try:
        return args.func(args) or 0
    except UserError as exc:
        print("ev3bike: error: %s" % exc, file=sys.stderr)
        return 2
    except BrokenPipeError:
        # The reader (e.g. `| head`) left: not an error of ours.
        sys.stdout = open(os.devnull, "w")
        return 0
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":
    sys.exit(main())
