#!/usr/bin/env bash
# Runs `swarm bench` of two builds alternately on this machine (A B A B …), so that a drift of
# the machine (another tenant, a thermal limit) falls on both builds alike, and writes every
# run's tables to OUT/A-<k>.md and OUT/B-<k>.md; then prints each run's calibration line and,
# for every table row that both builds have, the medians of A and B and their ratio B/A.
#
#   bench/scripts/compare.sh OLD/target/release/swarm target/release/swarm [-n RUNS] [-o OUT] -- --only engine,lockstep
#
# RUNS defaults to 3, OUT to bench-compare/. The flags after `--` go to every `swarm bench`.
set -euo pipefail
usage() { echo "usage: $0 SWARM_A SWARM_B [-n RUNS] [-o OUT] [-- BENCH_FLAGS…]" >&2; exit 2; }
[ $# -ge 2 ] || usage
a=$1 b=$2; shift 2
runs=3 out=bench-compare
while [ $# -gt 0 ]; do
    case $1 in
        -n) [ $# -ge 2 ] || usage; runs=$2; shift 2 ;;
        -o) [ $# -ge 2 ] || usage; out=$2; shift 2 ;;
        --) shift; break ;;
        *) echo "$0: $1: expected -n RUNS, -o OUT or -- before the bench flags" >&2; exit 2 ;;
    esac
done
case $runs in ''|*[!0-9]*|0) echo "$0: -n $runs: expected a count of runs, at least 1" >&2; exit 2 ;; esac
for s in "$a" "$b"; do
    [ -x "$s" ] || { echo "$0: $s: not an executable swarm" >&2; exit 2; }
done
mkdir -p "$out"
for k in $(seq 1 "$runs"); do
    for side in A B; do
        if [ $side = A ]; then exe=$a; else exe=$b; fi
        echo "== run $k of $runs: $side ($exe)" >&2
        "$exe" bench "$@" --markdown "$out/$side-$k.md" >/dev/null
    done
done
echo "calibration lines (A, then B, run by run):"
for k in $(seq 1 "$runs"); do
    for side in A B; do
        printf '  %s-%s: %s\n' "$side" "$k" "$(grep -h '^Calibration:' "$out/$side-$k.md" | cut -c14-)"
    done
done
# Every row `| name | value | …` whose second cell starts with a number: the median over the
# runs of each build, and B/A.
python3 - "$out" "$runs" <<'PY'
import re, statistics, sys
out, runs = sys.argv[1], int(sys.argv[2])
SCALE = {"k": 1e3, "M": 1e6, "G": 1e9}
def rows(path):
    found, table, previous = {}, "", ""
    for line in open(path, encoding="utf-8"):
        row = line.startswith("| ")
        if row and not previous.startswith("|"):
            # A table's first row is its header; its first cell names the table.
            table = line.strip().strip("|").split("|")[0].strip()
        previous = line
        if not row:
            continue
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        m = re.match(r"^([-+]?\d*\.?\d+(?:e[-+]?\d+)?)\s*([kMG])?\b", cells[1].replace(",", "")) if len(cells) > 1 else None
        if m and cells[0] != table:
            found[(table, cells[0])] = float(m.group(1)) * SCALE.get(m.group(2) or "", 1.0)
    return found
sides = {s: [rows(f"{out}/{s}-{k}.md") for k in range(1, runs + 1)] for s in "AB"}
keys = [k for k in sides["A"][0] if all(k in r for r in sides["A"] + sides["B"])]
print(f"\n{'row':70} {'A':>12} {'B':>12} {'B/A':>7}")
for key in keys:
    a = statistics.median(r[key] for r in sides["A"])
    b = statistics.median(r[key] for r in sides["B"])
    name = f"{key[0][:24]} | {key[1]}"[:70]
    print(f"{name:70} {a:12.4g} {b:12.4g} {b / a if a else float('nan'):7.3f}")
PY
echo "tables: $out/"
