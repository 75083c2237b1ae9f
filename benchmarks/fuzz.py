"""Thousands of seeded mutations of each input file type against each command, on demand.

The same mutations and judge as the fuzz test (ev3bike/testing/fuzz.py), more of
them and more seeds: per target (file type x command) it counts the cases tried,
refused with one clean line, run, ended in a traceback, and wrong (an input
changed, a refusal of several lines or naming nothing, a Python warning).

    python benchmarks/fuzz.py                 # 600 per target, 7 targets: 4,200 cases
    python benchmarks/fuzz.py --n 2000 --seed 7 --report    # lab report too (seconds per case)
    python benchmarks/fuzz.py --json benchmarks/results/fuzz.json

Exit status 1 when any case is a traceback or wrong (each is printed).
"""
import argparse
import collections
import json
import os
import shutil
import sys
import time

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, REPO)
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

from ev3bike.testing import fuzz  # noqa: E402
from ev3bike.testing import rides as ridegen  # noqa: E402
from ev3bike.testing.sweep import Sweep  # noqa: E402

MODEL = ("format: ev3bike-model/1\nname: nominal+deadzone\nparams: lego\nspeed_mps: 0.531\n"
         "effects:\n  - {name: deadzone, width: 0.08}\n")
KINDS = ("clean error", "ran", "traceback", "wrong")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--n", type=int, default=600, help="mutations per target (default 600)")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--report", action="store_true", help="also lab report --model (n/10 cases: ~2 s each)")
    ap.add_argument("--json", metavar="FILE", help="write the counts as JSON")
    args = ap.parse_args(argv)
    # the scratch directory goes whatever ends the run; a signal (SIGTERM too: it left the directory) stops it
    with Sweep("ev3bike-fuzz-", 1, "fuzz.py") as sweep:
        return _fuzz(args, sweep.directory)


def _fuzz(args, work):
    """:func:`main` once its arguments are read, in the scratch directory ``work``."""
    base = dict(log=ridegen.world_ride(os.path.join(work, "ride.csv"), seed=5, duration_s=4.0))
    for key, src in (("gains", os.path.join(REPO, "gains", "default.yaml")),
                     ("params", os.path.join(REPO, "ev3bike", "physics", "data", "lego.yaml"))):
        base[key] = os.path.join(work, os.path.basename(src))
        shutil.copy(src, base[key])
    base["model"] = os.path.join(work, "model.yaml")
    with open(base["model"], "w") as f:
        f.write(MODEL)
    cases = os.path.join(work, "cases")
    os.mkdir(cases)
    targets = [(t, args.n) for t in fuzz.targets(cases, base)]
    if args.report:
        log = base["log"]
        report = ("model", "ev3bike lab report --model", open(base["model"], "rb").read(),
                  lambda p: (fuzz.run_cli, ["lab", "report", log, "--model", p, "--no-diagnose", "--out",
                                            os.path.join(cases, "r%d.html" % id(p))], [p, log], [p, "--"]))
        targets.append((report, max(1, args.n // 10)))
    rows, bad, start = [], [], time.perf_counter()
    print("%-8s %-30s %6s %12s %6s %10s %6s %8s" % ("file", "command", "tried", "clean error", "ran",
                                                 "traceback", "wrong", "s"))
    for target, n in targets:
        t0 = time.perf_counter()
        outs = fuzz.run_target(target, cases, n, args.seed)
        count = collections.Counter(o.kind for o in outs)
        row = dict(file=target[0], command=target[1], tried=n, seconds=round(time.perf_counter() - t0, 1),
                   **{k: count.get(k, 0) for k in KINDS})
        rows.append(row)
        bad += [o for o in outs if o.kind in ("traceback", "wrong")]
        print("%-8s %-30s %6d %12d %6d %10d %6d %8.1f" % (row["file"], row["command"], n, row["clean error"],
                                                       row["ran"], row["traceback"], row["wrong"],
                                                       row["seconds"]))
    total = {k: sum(r[k] for r in rows) for k in ("tried",) + KINDS}
    print("%-39s %6d %12d %6d %10d %6d %8.1f" % ("all", total["tried"], total["clean error"], total["ran"],
                                               total["traceback"], total["wrong"], time.perf_counter() - start))
    for o in bad:
        print(repr(o))
    if args.json:
        with open(args.json, "w") as f:
            json.dump(dict(seed=args.seed, n=args.n, rows=rows, total=total), f, indent=1)
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
