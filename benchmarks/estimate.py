"""An estimate of one tick's cost on the brick, from the PC's counts and two documented brick figures.

    python benchmarks/estimate.py --syscalls S.json --cpu C.json

Nothing here ran on a brick. The model:

    tick_on_brick = N_sysfs * c_sysfs  +  T_pc * F

* ``N_sysfs``: sysfs system calls per tick (``syscalls.py``, deterministic).
* ``c_sysfs``: the brick's cost of one sysfs access, bracketed by the two
  figures of docs/benchmarks.md ("What the brick costs"): ~0.3 ms (stretch: a sensor read, two system
  calls and a ``duty_cycle_sp`` write took ~0.9 ms for all three) and ~0.9 ms
  (``os.pread`` on a kept-open fd, Python 3.4).
* ``T_pc``: CPU time of the tick's Python work on this PC (``cpu.py``), which
  includes this PC's (small) cost of the system calls on regular files.
* ``F``: how many times slower the brick runs the same CPython code (a 300 MHz
  ARM926EJ-S without FPU, CPython 3.5.3, against this PC's CPython). No
  interpreter benchmark on a brick was found (docs/benchmarks.md,
  "Not found"), so ``F`` comes from the one whole-interpreter figure there is:
  a bare ``python3`` starts in ~2 s on the brick (ev3dev-lang-python#937, in
  the same table) and ``F = 2 s / (CPU time of
  /usr/bin/python3 -c pass here)``, measured by ``cpu.py`` between its rides
  so that both see the same machine load. The brick's figure includes reading the
  SD card, so this ``F`` leans high for pure computation; the PC's ``T_pc``
  includes cold caches (the simulated bike runs between ticks), so it leans
  high too. The estimate is printed for ``F`` and ``F / 2``, each with both
  ``c_sysfs``, with the largest ``F`` that keeps the tick within its 10 ms
  period.
"""
import argparse
import json
import shutil
import sys

import _rig  # noqa: E402  (benchmarks/: the shared rig)

BRICK_START_S = 2.0               # ev3dev-lang-python#937: a bare python3 starts in ~2 s on the brick
C_SYSFS_MS = (0.3, 0.9)           # ev3dev/ev3dev#1341: ~0.9 ms for three accesses (stretch); ~0.9 ms per pread (Python 3.4)
PERIOD_MS = 10.0




def estimate(n_sys, t_pc_us, f, c_sys_ms):
    return n_sys * c_sys_ms + t_pc_us * 1e-3 * f


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--syscalls", required=True, help="the --json file of syscalls.py")
    parser.add_argument("--cpu", required=True, help="the --json file of cpu.py")
    parser.add_argument("--json", metavar="PATH", help="also write the figures to this file")
    args = parser.parse_args(argv)
    with open(args.syscalls) as f:
        sc = json.load(f)
    with open(args.cpu) as f:
        cpu = json.load(f)
    if "python_start_cpu_s" in cpu:
        # Measured by cpu.py between its rides: the same machine load as T_pc.
        python, start_s = cpu["python_start"], cpu["python_start_cpu_s"]
    else:
        python = shutil.which("python3", path="/usr/bin") or sys.executable
        start_s = _rig.start_cpu_s(python, repeat=7)
    f_start = BRICK_START_S / start_s
    rows = []
    for name, n_sys, t_pc in (("onboard", sc["onboard"]["per_tick"], cpu["onboard_cpu_us_per_tick"]),
                              ("onboard run phase", sc["onboard"]["per_tick"],
                               cpu["onboard_run_phase_cpu_us_per_tick"]),
                              ("baseline", sc["baseline"]["per_tick"], cpu["baseline_cpu_us_per_tick"])):
        cells = {}
        for f in (f_start / 2.0, f_start):
            for c in C_SYSFS_MS:
                cells["F=%.0f c=%.1f" % (f, c)] = estimate(n_sys, t_pc, f, c)
        fits = {("c=%.1f" % c): max(0.0, (PERIOD_MS - n_sys * c) / (t_pc * 1e-3)) for c in C_SYSFS_MS}
        rows.append({"runtime": name, "sysfs_per_tick": n_sys, "pc_cpu_us": t_pc,
                     "brick_ms": cells, "largest_F_within_10ms": fits})
    figures = {"python_start_cpu_s": start_s, "python": python, "F": f_start,
               "brick_start_s": BRICK_START_S, "c_sysfs_ms": C_SYSFS_MS, "rows": rows}
    print("anchor: %s -c pass takes %.1f ms CPU here, ~%.0f s on the brick -> F = %.0f"
          % (python, start_s * 1e3, BRICK_START_S, f_start))
    for r in rows:
        print("%-18s %5.2f sysfs/tick, %6.1f us PC CPU/tick -> brick ms: %s; largest F within 10 ms: %s"
              % (r["runtime"], r["sysfs_per_tick"], r["pc_cpu_us"],
                 ", ".join("%s: %.1f" % kv for kv in sorted(r["brick_ms"].items())),
                 ", ".join("%s: %.0f" % kv for kv in sorted(r["largest_F_within_10ms"].items()))))
    if args.json:
        with open(args.json, "w") as f:
            json.dump(figures, f, sort_keys=True, indent=1)
    print(json.dumps(figures, sort_keys=True))
    return 0


if __name__ == "__main__":
    sys.exit(main())
