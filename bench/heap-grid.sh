#!/usr/bin/env bash
# Heap angles of repose over a grid of shape × static friction × rolling friction (thesis
# Fig. 27 and Table 2), each heap run by `burdencal sim heap` and read through the same four side
# views as the calibration. Prints a markdown table: shape, μs, μr, particles, seeds, angle
# (mean of the seeds' four-view means) ± its standard error over seeds, height/base angle,
# porosity, wall time per heap.
# Usage: bench/heap-grid.sh [path/to/burdencal] [work dir]
#   environment: SHAPES ("sphere cylinder cone"), MU_S ("0.01 0.1 0.2 0.3 0.4"),
#   MU_R ("0.2 0.4 0.6"), PAIRS (instead of the grid: "shape:mu_s:mu_r ..."), N_SPHERE (1500),
#   N_CLUMP (500), SEEDS ("1"), THREADS (2)
set -euo pipefail
bin="$(realpath "${1:-build/cli/burdencal}")"
work="${2:-$(mktemp -d)}"
mkdir -p "$work"
threads="${THREADS:-2}"
seeds="${SEEDS:-1}"
if [ -n "${PAIRS:-}" ]; then
  points="$PAIRS"
else
  points=""
  for shape in ${SHAPES:-sphere cylinder cone}; do
    for mr in ${MU_R:-0.2 0.4 0.6}; do
      for ms in ${MU_S:-0.01 0.1 0.2 0.3 0.4}; do points="$points $shape:$ms:$mr"; done
    done
  done
fi
echo "| shape | μs | μr | particles | seeds | angle (°) | height/base (°) | porosity | wall s/heap |"
echo "|---|---|---|---|---|---|---|---|---|"
for p in $points; do
  IFS=: read -r shape ms mr <<< "$p"
  n="${N_SPHERE:-1500}"
  [ "$shape" != sphere ] && n="${N_CLUMP:-500}"
  dir="$work/$shape-$ms-$mr"
  mkdir -p "$dir"
  # Pellet-like material (thesis §4.1: 14 mm, 10/14 aspect for cylinders and cones) on a
  # steel table; e 0.42, table μs 0.5 (a lab table holds the bottom layer, as in the CI test).
  python3 - "$shape" "$ms" "$mr" "$dir/card.json" <<'EOF'
import json, sys
shape, ms, mr, out = sys.argv[1], float(sys.argv[2]), float(sys.argv[3]), sys.argv[4]
sh = {"kind": shape, "diameter_m": 0.014}
if shape != "sphere":
    sh["height_m"] = 0.014 * 10 / 14
json.dump({"format": "burdencal.card/1",
           "materials": {"pellet": {"density_kgm3": 3990, "youngs_modulus_pa": 5e7,
                                    "poisson_ratio": 0.24, "shape": sh},
                         "steel": {"density_kgm3": 7850, "youngs_modulus_pa": 5e7,
                                   "poisson_ratio": 0.3}},
           "pairs": {"pellet-pellet": {"static_friction": ms, "rolling_friction": mr,
                                       "restitution": 0.42},
                     "pellet-steel": {"static_friction": 0.5, "rolling_friction": 0.1,
                                      "restitution": 0.5}}}, open(out, "w"), indent=1)
EOF
  for s in $seeds; do
    [ -f "$dir/seed-$s/summary.json" ] && continue
    "$bin" sim heap --params "$dir/card.json" --material pellet --surface steel --n "$n" \
      --seed "$s" --threads "$threads" --out "$dir/seed-$s" > /dev/null 2> "$dir/seed-$s.log" ||
      echo "heap $shape μs $ms μr $mr seed $s failed: see $dir/seed-$s.log" >&2
  done
  python3 - "$dir" "$shape" "$ms" "$mr" "$n" $seeds <<'EOF'
import json, math, sys
d, shape, ms, mr, n, seeds = sys.argv[1], sys.argv[2], sys.argv[3], sys.argv[4], sys.argv[5], sys.argv[6:]
rows = []
for s in seeds:
    try:
        rows.append(json.load(open(f"{d}/seed-{s}/summary.json")))
    except FileNotFoundError:
        pass
def mean_se(key):
    v = [r[key] for r in rows if r.get(key) is not None]
    if not v:
        return "—"
    m = sum(v) / len(v)
    if len(v) < 2:
        return f"{m:.2f}"
    sd = math.sqrt(sum((x - m) ** 2 for x in v) / (len(v) - 1))
    return f"{m:.2f} ± {sd / math.sqrt(len(v)):.2f}"
wall = sum(r["wall_s"] for r in rows) / max(1, len(rows))
por = [r["porosity_mean"] for r in rows if r.get("porosity_mean") is not None]
print(f"| {shape} | {ms} | {mr} | {n} | {len(rows)} | {mean_se('angle_deg')} | "
      f"{mean_se('angle_height_base_deg')} | "
      f"{(sum(por) / len(por)) if por else float('nan'):.3f} | {wall:.0f} |")
EOF
done
