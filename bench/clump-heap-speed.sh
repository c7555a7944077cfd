#!/usr/bin/env bash
# Side by side: the same cone-clump heap (thesis §4.1 pellet, 14 × 10 mm cones, μs 0.3, μr 0.4
# on a steel table) run by two burdencal binaries in turn, REPEATS times each, and the ratio of
# their wall time per DEM step (the step counts may differ: a change of the rotor's rounding
# changes the heap's path, not its physics). Issue #10's "clump heaps faster".
# Usage: bench/clump-heap-speed.sh OLD_BINARY NEW_BINARY [work dir]
#   environment: N (500 cones), THREADS (2), REPEATS (2), SEED (1)
set -euo pipefail
old="$(realpath "$1")"
new="$(realpath "$2")"
work="${3:-$(mktemp -d)}"
mkdir -p "$work"
n="${N:-500}"
threads="${THREADS:-2}"
repeats="${REPEATS:-2}"
seed="${SEED:-1}"
cp "$(dirname "$0")/cone-pellet-card.json" "$work/card.json"
for r in $(seq 1 "$repeats"); do
  for which in old new; do
    bin="$old"
    [ "$which" = new ] && bin="$new"
    "$bin" sim heap --params "$work/card.json" --material pellet --surface steel --n "$n" \
      --seed "$seed" --threads "$threads" --out "$work/$which-$r" > /dev/null 2> "$work/$which-$r.log"
  done
done
python3 - "$work" "$repeats" <<'EOF'
import json, sys
work, repeats = sys.argv[1], int(sys.argv[2])
per = {}
for which in ("old", "new"):
    rows = [json.load(open(f"{work}/{which}-{r}/summary.json")) for r in range(1, repeats + 1)]
    per[which] = [x["wall_s"] / x["steps"] for x in rows]
    for x in rows:
        print(f"{which}: {x['n_particles']} cones, {x['steps']} steps, {x['wall_s']:.1f} s, "
              f"{1e3 * x['wall_s'] / x['steps']:.4f} ms/step, angle {x['angle_deg']:.2f} deg, "
              f"porosity {x['porosity_mean']:.3f}")
mo = sum(per["old"]) / len(per["old"])
mn = sum(per["new"]) / len(per["new"])
print(f"ratio old/new per step: {mo / mn:.3f} (mean of {repeats} runs each, alternated)")
EOF
