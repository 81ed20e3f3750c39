#!/usr/bin/env bash
# Issue 40's comparison: γ-only sweep points by `pipeline sweep` beside the
# same points by a Python loop over python-control and slycot (AB13DD),
# in the same run on the same machine. A benchmark, not a test: it
# installs python-control into a scratch virtual environment under target/.
#
#   benches/python_loop/run.sh [POINTS]     (default 40)
#
# The study under target/ is kept from one run to the next, each run's
# points new to its cache (their γ offset by the run's count): deleting a
# study of thousands of cache files just before measuring made every file
# the sweep then created slow to allocate (ext4 steps over inodes freed in
# the last minutes), a third of a two-stage point.
set -euo pipefail
cd "$(dirname "$0")/../.."
points="${1:-40}"
work="target/bench-python-loop"
mkdir -p "$work/study"
run=$(( $(cat "$work/study/runs" 2>/dev/null || echo 0) + 1 ))
echo "$run" > "$work/study/runs"
cargo build --release --quiet
bin="$PWD/target/release/pipeline"
cp -r configs raw_data "$work/study/"
if [ ! -x "$work/venv/bin/python" ]; then
    python3 -m venv "$work/venv"
    "$work/venv/bin/pip" install --quiet control==0.10.2 slycot==0.7.1 numpy
fi
cd "$work/study"
"$bin" run all > /dev/null 2>&1
sweep() { # name, stages line, offset of the γ values (new points each time)
    python3 - "$1" "$2" "$3" "$points" <<'PY'
import sys
name, stages, offset, n = sys.argv[1], sys.argv[2], float(sys.argv[3]), int(sys.argv[4])
g = ", ".join("[%.6g]" % (0.3 * (100.0 ** (i / (n - 1))) * (1 + offset)) for i in range(n))
open(name + ".toml", "w").write(
    'base = "configs/default.toml"\n' + stages + '\n[grid]\n"gains.gammas" = [' + g + "]\n")
PY
    local t0 t1
    t0=$(date +%s.%N)
    "$bin" sweep "$1.toml" > /dev/null 2>&1
    t1=$(date +%s.%N)
    python3 -c "print(f'pipeline sweep, $4: $points points in {$t1 - $t0:.2f} s: {$points / ($t1 - $t0):.1f} points/s')"
}
sweep short 'stages = ["gains", "closed_loop"]' "$(awk "BEGIN { print 1e-4 * (2 * $run) }")" 'stages = ["gains", "closed_loop"]'
sweep every '' "$(awk "BEGIN { print 1e-4 * (2 * $run + 1) }")" 'every stage but the report'
../venv/bin/python ../../../benches/python_loop/sweep_points.py results "$points"
