"""The BLAS kernel the tests run numpy on (tests/conftest.py pins it first)."""
import os


def pin_blas_kernel(cpuinfo="/proc/cpuinfo"):
    """OpenBLAS picks its kernels by the CPU (DYNAMIC_ARCH), and another kernel rounds a product's last
    digit otherwise: the committed gains files and the tests' exact figures were made with the
    ``Haswell`` kernels (docs/gains.md), which an AVX-512 machine would not take by itself (it takes
    ``SkylakeX``, and the drift tests fail there by 1 ulp). Pinned for this process and the processes it
    starts, before numpy is imported, where the CPU has what those kernels need; a user's own setting
    wins."""
    try:
        with open(cpuinfo) as f:
            flags = next((line.split(":", 1)[1].split() for line in f if line.startswith("flags")), [])
    except OSError:
        return
    if "avx2" in flags and "fma" in flags:
        os.environ.setdefault("OPENBLAS_CORETYPE", "Haswell")

