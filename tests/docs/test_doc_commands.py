"""Every command README.md and docs/*.md show runs as written (``doc_commands`` says which).

Each page runs in a fresh copy of the repository, as a user would type its commands after the
README's set-up line and ``. .venv/bin/activate`` (which README.md must say): the copy's ``.venv``
is the environment the tests run in. The page's commands run in the order shown,
one shell each, with no input (a ride that would wait for Enter ends). A command fails the page
when it exits non-zero, or when what its comment promises (a file, a line of output) is not so.
"""
import os
import shutil
import subprocess
import sys

import pytest

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from doc_commands import DOCS, ROOT, commands, is_synopsis, promises  # noqa: E402

#: commands a PC cannot run as written, each with why (matched by the start of the command)
NOT_HERE = {
    "python3 -m venv .venv": "the set-up line itself: the tests run in the environment it makes",
    ".venv/bin/python -m pytest": "the test suite itself",
    "python3 deploy/deploy.py": "copies the program to a brick over ssh (its --dry-run runs)",
    "ev3bike watch": "shows a brick's ride live until Ctrl-C (tests/telemetry run it, bounded, on loopback)",
    "ev3bike fetch": "copies a brick's logs over ssh (tests/telemetry/test_fetch.py, through a local stand-in)",
}
#: commands that take minutes (benchmarks): run with EV3BIKE_DOC_SLOW=1
SLOW = ("python benchmarks/", "/usr/bin/time -v python benchmarks/",
        "python -m ev3bike.view.benchmark")
TIMEOUT_S = 600
#: what README.md tells a user to type after its set-up line (the test below holds it to that)
ACTIVATE = ". .venv/bin/activate"


def skipped(text):
    for start, why in NOT_HERE.items():
        if text.startswith(start) and "--dry-run" not in text:
            return why
    if text.startswith(SLOW) and not os.environ.get("EV3BIKE_DOC_SLOW"):
        return "a benchmark (minutes): EV3BIKE_DOC_SLOW=1 runs it"
    return None


def user_copy(tmp_path):
    """The repository as a user has it after the README's set-up line: its files (tracked, or new and
    not ignored: no logs or pages of earlier runs) and ``.venv``, the environment of these tests."""
    here = tmp_path / "ev3bike"
    files = subprocess.run(["git", "ls-files", "--cached", "--others", "--exclude-standard", "-z"], cwd=str(ROOT),
                           capture_output=True, text=True)
    if files.returncode == 0:
        for name in filter(None, files.stdout.split("\0")):
            src = ROOT / name
            if src.is_file():
                (here / name).parent.mkdir(parents=True, exist_ok=True)
                shutil.copy2(str(src), str(here / name))
    else:                       # not a git checkout (an unpacked archive): all of it
        shutil.copytree(str(ROOT), str(here), ignore=shutil.ignore_patterns(".venv", "logs", "__pycache__"))
    os.symlink(sys.prefix, str(here / ".venv"))
    return here


def run_page(doc, tmp_path):
    here = user_copy(tmp_path)
    env = dict(os.environ)
    failures, ran = [], 0
    for cmd in commands(doc):
        if is_synopsis(cmd.text) or skipped(cmd.text):
            continue
        run = subprocess.run(["bash", "-c", ACTIVATE + " && " + cmd.text], cwd=str(here), env=env, stdin=subprocess.DEVNULL,
                             capture_output=True, text=True, timeout=TIMEOUT_S)
        ran += 1
        files, said = promises(cmd.text)
        wrong = []
        if run.returncode != 0:
            wrong.append("exit %d" % run.returncode)
        wrong += ["no %s" % f for f in files if not (here / f).exists()]
        wrong += ["output lacks %r" % s for s in said if s not in run.stdout + run.stderr]
        if wrong:
            tail = (run.stderr.strip() or run.stdout.strip()).splitlines()[-3:]
            failures.append("%s: %s: %s\n    %s" % (cmd.where, cmd.text, ", ".join(wrong), "\n    ".join(tail)))
    return ran, failures


@pytest.mark.parametrize("doc", DOCS, ids=[d.name for d in DOCS])
def test_the_commands_of_a_page_run_as_written(doc, tmp_path):
    if not os.path.exists(os.path.join(sys.prefix, "bin", "activate")):
        pytest.skip("the tests do not run in a virtual environment (README's set-up line makes one)")
    ran, failures = run_page(doc, tmp_path)
    assert not failures, "%d of %d commands fail:\n%s" % (len(failures), ran, "\n".join(failures))


def test_the_readme_says_how_to_reach_its_commands():
    # its set-up line makes .venv but activates nothing: the commands after it need the activation
    text = (ROOT / "README.md").read_text()
    assert "`%s`" % ACTIVATE in text
