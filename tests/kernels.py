"""The numeric kernels the tests run numpy on (tests/conftest.py pins them before numpy is imported).

The committed gains files and the tests' exact figures were made on an AVX2 machine: OpenBLAS's ``Haswell``
kernels and numpy's AVX2 loops (docs/gains.md). An AVX-512 machine takes other kernels by itself (OpenBLAS
``SkylakeX``, numpy's ``X86_V4`` / ``AVX512_ICL`` loops), which round the last digit otherwise: the exact
drift tests then fail by an ulp, and the tuning search, which amplifies an ulp, ends elsewhere (its
0.531 m/s entry 7.6 relative off the file's; with both pins, 0.0). Pinned for the test process and the
processes it starts, where the CPU has what the pinned kernels need; a user's own setting wins.
"""
import os

# numpy's names for its AVX-512 dispatch targets (numpy >= 2.4: x86-64-v4 and the two extensions);
# an older numpy names them otherwise, and warns on a name it does not know, so it is left alone.
NUMPY_AVX512 = "X86_V4 AVX512_ICL AVX512_SPR"


def _cpu_flags(cpuinfo):
    try:
        with open(cpuinfo) as f:
            return next((line.split(":", 1)[1].split() for line in f if line.startswith("flags")), [])
    except OSError:
        return []


def _numpy_version():
    from importlib import metadata         # the installed numpy's version, without importing it
    try:
        return tuple(int(part) for part in metadata.version("numpy").split(".")[:2])
    except (metadata.PackageNotFoundError, ValueError):
        return (0, 0)


def pin_kernels(cpuinfo="/proc/cpuinfo", numpy_version=None):
    """Set ``OPENBLAS_CORETYPE=Haswell`` (needs AVX2 and FMA) and, on an AVX-512 CPU with numpy >= 2.4,
    ``NPY_DISABLE_CPU_FEATURES`` to numpy's AVX-512 targets; each only where it is not set already."""
    flags = _cpu_flags(cpuinfo)
    if "avx2" in flags and "fma" in flags:
        os.environ.setdefault("OPENBLAS_CORETYPE", "Haswell")
    if "avx512f" in flags and (numpy_version or _numpy_version()) >= (2, 4):
        os.environ.setdefault("NPY_DISABLE_CPU_FEATURES", NUMPY_AVX512)
