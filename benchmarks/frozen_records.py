"""What a frozen record class costs to make: ``@dataclass(frozen=True)`` against :func:`ev3bike.physics.records.frozen`.

A fresh class of 13 float fields (session 10's figure was of a 13-field class) made ``--classes`` times each way,
best of ``--repeat``: the standard library writes six methods out as source and compiles them per class,
``frozen`` takes them from one base class. The milliseconds move with the machine's load (a factor of ~2 at load
2-5); the ratio is the figure (docs/sim.md, session 10's "Frozen records").
"""
import argparse
import dataclasses
import os
import sys
import timeit

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
from ev3bike.physics.records import Frozen, frozen  # noqa: E402

FIELDS = 13


def _namespace():
    return {"__annotations__": {"f%d" % i: float for i in range(FIELDS)}}


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--classes", type=int, default=50, help="classes made per timing (default 50)")
    parser.add_argument("--repeat", type=int, default=5, help="timings each way, the best taken (default 5)")
    args = parser.parse_args(argv)
    if args.classes < 1 or args.repeat < 1:
        parser.error("--classes and --repeat are positive whole numbers")
    std = min(timeit.repeat(lambda: dataclasses.dataclass(frozen=True)(type("R", (object,), _namespace())),
                            number=args.classes, repeat=args.repeat)) / args.classes
    own = min(timeit.repeat(lambda: frozen(type("R", (Frozen,), _namespace())),
                            number=args.classes, repeat=args.repeat)) / args.classes
    print("a %d-float class: dataclass(frozen=True) %.3f ms, records.frozen %.3f ms: %.1fx"
          % (FIELDS, std * 1e3, own * 1e3, std / own))
    return 0


if __name__ == "__main__":
    sys.exit(main())
