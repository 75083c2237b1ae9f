"""The gains loader's tests again, under the brick's own PyYAML.

ev3dev-stretch's python3-yaml is Debian stretch's, PyYAML 3.12 (2016); this
machine's is 6.x. The gains loader (ev3bike/onboard/gains.py over
ev3bike/onboard/safe_yaml.py) subclasses PyYAML's composer and constructor and
runs before any motor moves, so a difference between the two versions (a
refusal that became a traceback, a value read otherwise) would first show on a
user's brick. Here the loader's own tests run in a child interpreter whose
``yaml`` is 3.12's pure-Python package, as benchmarks/emulated_brick/setup.sh
fetches it from PyPI's source archive.

Not covered: 3.12's C parser over libyaml 0.1.7 (the brick's pair; no registry
here has that libyaml), which safe_yaml takes for conservative text only.
"""
import os
import subprocess
import sys

import pytest

from ev3bike.testing.emulated import default_cache

HERE = os.path.dirname(os.path.abspath(__file__))
REPO = os.path.dirname(os.path.dirname(HERE))
PYYAML_312 = os.path.join(default_cache(), "pyyaml-3.12")
#: The onboard YAML readers' tests: hostile files, the gains loader, its schema, the node cache.
LOADER_TESTS = ["test_gains_hostile.py", "test_onboard_gains.py", "test_onboard_schema.py",
                "test_safe_yaml_cache.py"]

# The child: PyYAML 3.12 first on the path, checked, then pytest on the loader's tests.
# collections.Hashable left Python in 3.10; 3.12's constructor names it (the brick's 3.5 has it).
CHILD = r"""
import collections, collections.abc, sys
collections.Hashable = collections.abc.Hashable
sys.path.insert(0, sys.argv[1])
import yaml
assert yaml.__version__ == "3.12" and yaml.__file__.startswith(sys.argv[1]), yaml.__file__
print("child yaml", yaml.__version__, "libyaml" if yaml.__with_libyaml__ else "pure")
import pytest
sys.exit(pytest.main(["-q", "-p", "no:cacheprovider", "-x"] + sys.argv[2:]))
"""


@pytest.mark.skipif(not os.path.exists(os.path.join(PYYAML_312, "yaml", "__init__.py")),
                    reason="no PyYAML 3.12 in %s (sudo bash benchmarks/emulated_brick/setup.sh)" % PYYAML_312)
def test_the_gains_loaders_tests_pass_under_the_bricks_pyyaml_3_12():
    run = subprocess.run(
        [sys.executable, "-c", CHILD, PYYAML_312] + [os.path.join(HERE, name) for name in LOADER_TESTS],
        cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, universal_newlines=True, timeout=600)
    tail = run.stdout[-3000:]
    assert "child yaml 3.12 pure" in run.stdout, tail
    assert run.returncode == 0, tail
    assert " passed" in tail and " failed" not in tail, tail
