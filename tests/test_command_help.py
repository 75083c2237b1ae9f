"""Every command answers ``--help``, and says what each of its options and arguments is.

argparse formats the help lazily, so a stray ``%`` in a help text only shows when a user asks
for it; an option without help is a blank line in that text. Walked: ``ev3bike`` and every
subcommand, ``python3 -m ev3bike`` (the ride, with the simulated bike's options) and
``python3 -m ev3bike motor-step``.
"""
import argparse
import subprocess
import sys

import pytest

from ev3bike.cli import all_parsers, build_parser
from ev3bike.onboard import main as ride_main
from ev3bike.onboard import motorstep
from ev3bike.sim import backend as fake


def _parsers():
    found = [(p.prog, p) for p in all_parsers(build_parser())]
    found.append(("python3 -m ev3bike", ride_main.build_parser(fake)))
    found.append(("python3 -m ev3bike motor-step", motorstep.build_parser(fake)))
    return found


PARSERS = _parsers()


@pytest.mark.parametrize("prog,parser", PARSERS, ids=[p for p, _ in PARSERS])
def test_help_names_every_option_and_argument(prog, parser, capsys):
    with pytest.raises(SystemExit) as done:
        parser.parse_args(["--help"])
    assert done.value.code == 0
    assert "usage:" in capsys.readouterr().out
    silent = [a.option_strings[0] if a.option_strings else a.dest for a in parser._actions
              if not isinstance(a, (argparse._HelpAction, argparse._VersionAction, argparse._SubParsersAction))
              and a.help is not argparse.SUPPRESS and not (a.help or "").strip()]
    assert not silent, "%s: no help for %s" % (prog, ", ".join(silent))
    assert parser.allow_abbrev is False, "%s takes abbreviated options" % prog


def test_an_abbreviated_option_is_refused(capsys):
    # --mod is not --model: refused, not silently taken for it
    with pytest.raises(SystemExit) as done:
        build_parser().parse_args(["lab", "diagnose", "ride.csv", "--mod", "lego"])
    assert done.value.code == 2
    assert "unrecognized arguments: --mod" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        ride_main.build_parser(fake).parse_args(["--onc"])


def test_python_m_ev3bike_help_names_its_options():
    run = subprocess.run([sys.executable, "-m", "ev3bike", "--help"], capture_output=True, text=True, timeout=60)
    assert run.returncode == 0 and "--once" in run.stdout and "--gains" in run.stdout, run.stderr


def test_motor_step_help_is_about_the_motor(tmp_path):
    # on a PC without motors: the help, and no word of riding
    run = subprocess.run([sys.executable, "-m", "ev3bike", "motor-step", "--help"], capture_output=True,
                         text=True, timeout=60, cwd=str(tmp_path))
    assert run.returncode == 0 and "--duty" in run.stdout and "--seed" in run.stdout, run.stderr
    assert "riding" not in run.stdout + run.stderr
