"""The tests' numeric kernels are pinned (tests/conftest.py, tests/kernels.py): the committed gains files'
exact numbers are OpenBLAS's ``Haswell`` kernels' and numpy's AVX2 loops' (docs/gains.md); an AVX-512
machine's own choice rounds the design's products otherwise, and the drift tests then fail."""
import os
import subprocess
import sys

import pytest

from kernels import NUMPY_AVX512, _cpu_flags, _numpy_version, pin_kernels

FLAGS = _cpu_flags("/proc/cpuinfo")


@pytest.mark.skipif(not ("avx2" in FLAGS and "fma" in FLAGS), reason="the Haswell kernels need AVX2 and FMA")
def test_numpy_in_a_test_process_takes_the_haswell_kernels():
    # a process the tests start inherits the pin; OpenBLAS names the core it took on stderr
    done = subprocess.run([sys.executable, "-c", "import numpy; numpy.ones((4, 4)) @ numpy.ones(4)"],
                          env=dict(os.environ, OPENBLAS_VERBOSE="2"), stdout=subprocess.PIPE,
                          stderr=subprocess.PIPE, universal_newlines=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert "Core: Haswell" in done.stderr, done.stderr


@pytest.mark.skipif("avx512f" not in FLAGS or _numpy_version() < (2, 4),
                    reason="no AVX-512 here (numpy's AVX2 loops are its own choice), or a numpy before 2.4 (not pinned)")
def test_numpy_in_a_test_process_leaves_its_avx512_loops_out():
    from numpy._core._multiarray_umath import __cpu_features__
    assert [name for name in NUMPY_AVX512.split() if __cpu_features__.get(name)] == []
    assert __cpu_features__["X86_V3"]                 # AVX2 stays


def test_the_pins_follow_the_cpu(tmp_path, monkeypatch):
    for name in ("OPENBLAS_CORETYPE", "NPY_DISABLE_CPU_FEATURES"):
        monkeypatch.delenv(name, raising=False)
    info = tmp_path / "cpuinfo"
    info.write_text("processor\t: 0\nflags\t\t: fpu sse sse2 ssse3 sse4_1 sse4_2 avx\n")
    pin_kernels(str(info), numpy_version=(2, 4))
    assert "OPENBLAS_CORETYPE" not in os.environ and "NPY_DISABLE_CPU_FEATURES" not in os.environ
    info.write_text("processor\t: 0\nflags\t\t: fpu sse sse2 avx avx2 fma\n")
    pin_kernels(str(info), numpy_version=(2, 4))
    assert os.environ["OPENBLAS_CORETYPE"] == "Haswell" and "NPY_DISABLE_CPU_FEATURES" not in os.environ
    info.write_text("processor\t: 0\nflags\t\t: fpu sse sse2 avx avx2 fma avx512f\n")
    pin_kernels(str(info), numpy_version=(2, 3))           # names it does not know: left alone
    assert "NPY_DISABLE_CPU_FEATURES" not in os.environ
    pin_kernels(str(info), numpy_version=(2, 4))
    assert os.environ["NPY_DISABLE_CPU_FEATURES"] == NUMPY_AVX512


def test_a_users_own_settings_win(tmp_path, monkeypatch):
    monkeypatch.setenv("OPENBLAS_CORETYPE", "Sandybridge")
    monkeypatch.setenv("NPY_DISABLE_CPU_FEATURES", "AVX512_SPR")
    info = tmp_path / "cpuinfo"
    info.write_text("flags\t\t: fpu avx avx2 fma avx512f\n")
    pin_kernels(str(info), numpy_version=(2, 4))
    assert (os.environ["OPENBLAS_CORETYPE"], os.environ["NPY_DISABLE_CPU_FEATURES"]) == ("Sandybridge", "AVX512_SPR")
