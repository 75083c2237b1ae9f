"""The kept-file tests' set-up (tests/onboard/test_gains_kept.py, tests/physics/test_params_kept.py): a
shipped file copied where a test may edit it byte by byte."""
import os
import shutil


def copied(source, folder):
    """``(path, text)``: the file ``source`` copied into ``folder`` (a test's ``tmp_path``) and its text."""
    path = os.path.join(str(folder), os.path.basename(source))
    shutil.copy(source, path)
    with open(path) as f:
        return path, f.read()
