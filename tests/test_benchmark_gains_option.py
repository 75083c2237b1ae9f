"""benchmarks/cpu.py's and emulated.py's ``--gains FILE``: a file the brick's loader refuses is one line naming it
(the loader's own words, no usage block), exit 2, before any ride and before the scratch directory is made. Run as the user runs
them, real processes."""
import os
import subprocess
import sys

import pytest

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


@pytest.mark.parametrize("script", ["cpu", "emulated"])
@pytest.mark.parametrize("text, words", [(None, "cannot read"), ("format: ev3bike-gains/1\n", "provenance")])
def test_a_gains_file_the_loader_refuses_is_one_line_before_any_ride(script, text, words, tmp_path):
    gains = tmp_path / "g.yaml"
    if text is not None:
        gains.write_text(text)
    scratch = tmp_path / "tmp"
    scratch.mkdir()
    env = dict(os.environ, TMPDIR=str(scratch))
    done = subprocess.run([sys.executable, os.path.join(REPO, "benchmarks", script + ".py"), "--gains", str(gains)],
                          stdout=subprocess.PIPE, stderr=subprocess.PIPE, universal_newlines=True, env=env,
                          timeout=120)
    assert done.returncode == 2, done.stderr
    (line,) = done.stderr.strip().splitlines()          # no usage block before it
    assert line.startswith("%s.py: error: --gains: %s" % (script, gains)) and words in line, done.stderr
    assert "Traceback" not in done.stderr and done.stdout == ""
    assert os.listdir(str(scratch)) == []          # no ride's tree, log or Sweep directory
