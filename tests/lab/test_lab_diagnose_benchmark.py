"""benchmarks/lab_diagnose.py LOG: a log it cannot diagnose is one line, exit 2, not a traceback; a log whose gains
file is gone is refused before the diagnosis's work. Run as the user runs it, a real process."""
import os
import subprocess
import sys

REPO = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


def test_a_log_whose_gains_file_is_gone_is_one_line(nominal_ride, tmp_path):
    gone = tmp_path / "gone.yaml"
    with open(nominal_ride) as f:
        text = f.read()
    lines = text.splitlines(True)
    at = [i for i, line in enumerate(lines) if line.startswith("# gains: ")]
    assert len(at) == 1
    lines[at[0]] = "# gains: %s\n" % gone
    log = tmp_path / "ride.csv"
    log.write_text("".join(lines))
    done = subprocess.run([sys.executable, os.path.join(REPO, "benchmarks", "lab_diagnose.py"), str(log)],
                          stdout=subprocess.PIPE, stderr=subprocess.PIPE, universal_newlines=True, timeout=300)
    assert done.returncode == 2, done.stderr
    assert done.stderr.strip().splitlines() == ["lab_diagnose.py: %s: gains file: cannot read %s: No such file or "
                                                "directory" % (gone, gone)]
    assert done.stdout == ""            # nothing diagnosed, no figure printed
