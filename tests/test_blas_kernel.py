"""The tests' BLAS kernel is pinned (tests/conftest.py, tests/blas_kernel.py): the committed gains files' exact numbers are the
``Haswell`` kernels' (docs/gains.md), and an AVX-512 machine's own choice (``SkylakeX``) rounds the
design's products otherwise (the drift tests then fail by an ulp)."""
import os
import subprocess
import sys

import pytest

from blas_kernel import pin_blas_kernel


def _has(flags):
    with open("/proc/cpuinfo") as f:
        line = next((line for line in f if line.startswith("flags")), "")
    return all(flag in line.split() for flag in flags)


@pytest.mark.skipif(not os.path.exists("/proc/cpuinfo") or not _has(("avx2", "fma")),
                    reason="the Haswell kernels need AVX2 and FMA")
def test_numpy_in_a_test_process_takes_the_haswell_kernels():
    # a process the tests start inherits the pin; OpenBLAS names the core it took on stderr
    done = subprocess.run([sys.executable, "-c", "import numpy; numpy.ones((4, 4)) @ numpy.ones(4)"],
                          env=dict(os.environ, OPENBLAS_VERBOSE="2"), stdout=subprocess.PIPE,
                          stderr=subprocess.PIPE, universal_newlines=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert "Core: Haswell" in done.stderr, done.stderr


def test_the_pin_is_left_out_on_a_cpu_without_avx2(tmp_path, monkeypatch):
    monkeypatch.delenv("OPENBLAS_CORETYPE", raising=False)
    info = tmp_path / "cpuinfo"
    info.write_text("processor\t: 0\nflags\t\t: fpu sse sse2 ssse3 sse4_1 sse4_2 avx\n")
    pin_blas_kernel(str(info))
    assert "OPENBLAS_CORETYPE" not in os.environ
    info.write_text("processor\t: 0\nflags\t\t: fpu sse sse2 avx avx2 fma avx512f\n")
    pin_blas_kernel(str(info))
    assert os.environ["OPENBLAS_CORETYPE"] == "Haswell"


def test_a_users_own_kernel_setting_wins(tmp_path, monkeypatch):
    monkeypatch.setenv("OPENBLAS_CORETYPE", "Sandybridge")
    info = tmp_path / "cpuinfo"
    info.write_text("flags\t\t: fpu avx avx2 fma\n")
    pin_blas_kernel(str(info))
    assert os.environ["OPENBLAS_CORETYPE"] == "Sandybridge"
