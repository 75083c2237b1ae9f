#!/usr/bin/env bash
# Run every benchmark; figures to benchmarks/results/*.json and *.txt (see RESULTS.md).
set -euo pipefail
cd "$(dirname "$0")/.."
py="${PYTHON:-python}"   # the environment's (README: . .venv/bin/activate), or PYTHON=path
out=benchmarks/results
mkdir -p "$out"
"$py" benchmarks/syscalls.py --json "$out/syscalls.json" | tee "$out/syscalls.txt"
"$py" benchmarks/cpu.py --repeat 7 --json "$out/cpu.json" 2>/dev/null | tee "$out/cpu.txt"
"$py" benchmarks/startup.py --repeat 3 --json "$out/startup.json" 2>/dev/null | tee "$out/startup.txt"
"$py" benchmarks/estimate.py --syscalls "$out/syscalls.json" --cpu "$out/cpu.json" \
    --json "$out/estimate.json" 2>/dev/null | tee "$out/estimate.txt"
# The emulated brick, where benchmarks/emulated_brick/setup.sh has run (it needs root once).
if "$py" -c "import sys; sys.path.insert(0, '.'); from ev3bike.testing import emulated; sys.exit(emulated.missing() is not None)"; then
    "$py" benchmarks/emulated.py --json "$out/emulated.json" 2>/dev/null | tee "$out/emulated.txt"
else
    echo "emulated brick: not set up here (bash benchmarks/emulated_brick/setup.sh, as root); skipped"
fi
"$py" benchmarks/sim_speed.py --calls --json "$out/sim_speed.json" | tee "$out/sim_speed.txt"
