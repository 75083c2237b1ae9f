"""The kept-file tests' set-up (tests/onboard/test_gains_kept.py, tests/physics/test_params_kept.py): a
shipped file copied where a test may edit it byte by byte, and a gains file loaded as if for the first time."""
import os
import shutil

from ev3bike.onboard import safe_yaml
from ev3bike.onboard.gains import load_gains


def copied(source, folder):
    """``(path, text)``: the file ``source`` copied into ``folder`` (a test's ``tmp_path``) and its text."""
    path = os.path.join(str(folder), os.path.basename(source))
    shutil.copy(source, path)
    with open(path) as f:
        return path, f.read()


def gains_afresh(path):
    """``load_gains(path)`` as a fresh process loads it: parsed (the YAML reader's kept nodes forgotten
    first), constructed and checked, kept nowhere: what a kept result must equal."""
    safe_yaml.clear_cache()
    return load_gains(path)
