#!/bin/sh
# Instructions of simulated rides, counted by valgrind's cachegrind: deterministic whatever the machine's
# load, where a wall clock on a shared 2-core machine moves ~1.5x minute to minute (docs/sim.md, "Speed").
#
#   sh benchmarks/count_instructions.sh K [sim_speed.py options, e.g. --obstacle-m none --time-limit 60 --effect SPEC]
#
# runs `python benchmarks/sim_speed.py --ride-only K OPTIONS` (imports, then K rides) under cachegrind and
# prints "K COUNT". A later default ride = (count at K=3 - count at K=1) / 2, a process's first = K=1 - K=0,
# a later 64-s sweep ride (--obstacle-m none --time-limit 60) = K=2 - K=1.
# The bytecode is cached as a user's venv has it: in PYTHONPYCACHEPREFIX (default: a directory under /tmp),
# filled by one plain run first; PYTHONDONTWRITEBYTECODE is unset for it (with it set, every process would
# compile every module and count that). PYTHONHASHSEED=0 fixes the hash order. PYTHON picks the interpreter.
set -e
K=${1:?"usage: sh benchmarks/count_instructions.sh K [sim_speed.py options]"}
shift
HERE=$(cd "$(dirname "$0")" && pwd)
PYTHON=${PYTHON:-python3}
export PYTHONHASHSEED=0 OPENBLAS_NUM_THREADS=1
export PYTHONPYCACHEPREFIX="${PYTHONPYCACHEPREFIX:-${TMPDIR:-/tmp}/ev3bike-count-pyc}"
unset PYTHONDONTWRITEBYTECODE
"$PYTHON" "$HERE/sim_speed.py" --ride-only 1 "$@" > /dev/null
OUT=$(mktemp -d)
trap 'rm -rf "$OUT"' EXIT
valgrind --tool=cachegrind --cache-sim=no --cachegrind-out-file="$OUT/cg.out" \
    "$PYTHON" "$HERE/sim_speed.py" --ride-only "$K" "$@" > "$OUT/log" 2>&1
echo "$K $(sed -n 's/.*I *refs: *//p' "$OUT/log" | tr -d ,)"
