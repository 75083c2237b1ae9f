"""Check the icount plugin against an ARM program whose instruction count is known.

    python benchmarks/emulated_brick/check_counter.py [--cache DIR] [--loops N]

The program (assembled here with binutils' arm-linux-gnueabi-as and -ld) runs a
two-instruction loop N times, makes a getpid() and exits:

    ldr r0, count           1 instruction (a load from memory: count: .word N)
    1: subs r0, r0, #1      \\ 2 N
       bne 1b               /
    mov r7, #20; svc 0      getpid: the count logged here must be 2 N + 3
    mov r0, #0; mov r7, #1; svc 0   exit: 2 N + 6

and N + 2 translation blocks (the first ends at the first bne, then one per
further pass of the loop, then the two system calls' blocks), one memory
access (the load of N). Exits non-zero (one line saying what
differs) unless every count is exact.
"""
import argparse
import os
import subprocess
import sys
import tempfile

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.dirname(os.path.dirname(HERE)))

from ev3bike.testing import emulated  # noqa: E402

SOURCE = """
    .arch armv5te
    .global _start
_start:
    ldr r0, count
1:  subs r0, r0, #1
    bne 1b
    mov r7, #20
    svc 0
    mov r0, #0
    mov r7, #1
    svc 0
count:
    .word %d
"""


def run(cache, loops):
    with tempfile.TemporaryDirectory() as tmp:
        src, obj, exe, out = (os.path.join(tmp, n) for n in ("k.s", "k.o", "k", "k.icount"))
        with open(src, "w") as f:
            f.write(SOURCE % loops)
        subprocess.run(["arm-linux-gnueabi-as", "-o", obj, src], check=True)
        subprocess.run(["arm-linux-gnueabi-ld", "-o", exe, obj], check=True)
        subprocess.run([emulated.QEMU, "-cpu", "arm926", "-plugin",
                        "%s,out=%s" % (emulated.plugin_path(cache), out), exe], check=True)
        trace = emulated.read_trace(out)
    getpid = [s for s in trace.syscalls if s.num == 20]
    want = (2 * loops + 3, 2 * loops + 6, loops + 2, 1)
    got = (getpid[0].count if getpid else None, trace.total, trace.blocks, trace.mem)
    return want, got


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cache", default=emulated.default_cache())
    parser.add_argument("--loops", type=int, default=1000000)
    args = parser.parse_args(argv)
    want, got = run(args.cache, args.loops)
    if want != got:
        print("icount plugin: counted (instructions at getpid, at exit, blocks, memory accesses) %s, "
              "the program runs %s" % (got, want))
        return 1
    print("icount plugin: exact on the known program (%d and %d instructions, %d blocks, %d memory access)" % want)
    return 0


if __name__ == "__main__":
    sys.exit(main())
