"""Every ``ev3bike`` command and subcommand answers ``--help`` (argparse formats the help lazily,
so a stray ``%`` in a help text only shows when a user asks for it)."""
import subprocess
import sys

import pytest

from ev3bike.cli import build_parser


def _commands():
    parser = build_parser()
    found = [[]]
    for action in parser._subparsers._group_actions:
        for name, sub in action.choices.items():
            found.append([name])
            for subaction in getattr(sub, "_subparsers", None) and sub._subparsers._group_actions or []:
                found.extend([name, subname] for subname in subaction.choices)
    return found


@pytest.mark.parametrize("words", _commands(), ids=lambda w: " ".join(w) or "ev3bike")
def test_help(words, capsys):
    with pytest.raises(SystemExit) as done:
        build_parser().parse_args(words + ["--help"])
    assert done.value.code == 0
    assert "usage:" in capsys.readouterr().out


def test_python_m_ev3bike_help_names_its_options():
    run = subprocess.run([sys.executable, "-m", "ev3bike", "--help"], capture_output=True, text=True, timeout=60)
    assert run.returncode == 0 and "--once" in run.stdout and "--gains" in run.stdout, run.stderr
