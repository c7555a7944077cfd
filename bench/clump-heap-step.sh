#!/usr/bin/env bash
# Paired by filling: the same cone-clump heaps (thesis §4.1 pellet, 14 × 10 mm cones, μs 0.3,
# μr 0.4 on a steel table: bench/cone-pellet-card.json, as in bench/clump-heap-speed.sh) run
# with the reference options and with a variant (a longer time step, a softer Young's modulus),
# and the paired differences of what a calibration reads off a heap: the four-view angle, the
# height/base angle, the bottom boxes' porosity (Eq. 15), the coordination number; each as
# mean ± standard error over the seeds and the equivalence bound |d̄| + t₀.₉₅ se, and the ratio
# of DEM steps and of wall time. Issue #10's "clump heaps faster ... without changing its angle
# or porosity beyond seed noise".
# Usage: bench/clump-heap-step.sh [path/to/burdencal] [work dir]
#   environment: VARIANT ("--rayleigh-fraction 0.5": a clump heap's default step), REFERENCE
#   ("--rayleigh-fraction 0.15": the sphere heaps' step, the clumps' before 2026-12-18), N (1000 cones),
#   SEEDS ("1 2 3 4 5 6 7 8 9 10"), JOBS (2 heaps at a time, one thread each)
set -euo pipefail
bin="$(realpath "${1:-build/cli/burdencal}")"
work="${2:-$(mktemp -d)}"
mkdir -p "$work"
n="${N:-1000}"
seeds="${SEEDS:-1 2 3 4 5 6 7 8 9 10}"
variant="${VARIANT---rayleigh-fraction 0.5}"
reference="${REFERENCE---rayleigh-fraction 0.15}"
cp "$(dirname "$0")/cone-pellet-card.json" "$work/card.json"
jobs_file="$work/jobs"
: > "$jobs_file"
for s in $seeds; do
  echo "reference $s $reference" >> "$jobs_file"
  echo "variant $s $variant" >> "$jobs_file"
done
export bin work n
# One heap per line: which, seed, options. A finished heap (summary.json) is not run again.
xargs -P "${JOBS:-2}" -L 1 bash -c '
  dir="$work/$0-$1" seed="$1"; shift
  [ -f "$dir/summary.json" ] && exit 0
  "$bin" sim heap --params "$work/card.json" --material pellet --surface steel --n "$n" \
    --seed "$seed" --threads 1 "$@" --out "$dir" > /dev/null 2> "$dir.log"
' < "$jobs_file"
python3 - "$work" "$seeds" "$reference" "$variant" <<'EOF'
import json, math, statistics as st, sys
work, seeds, ref_opts, var_opts = sys.argv[1], [int(s) for s in sys.argv[2].split()], sys.argv[3], sys.argv[4]
# One-sided 95 % Student t by degrees of freedom (the equivalence tests' StudentT95).
t95 = [6.314, 2.920, 2.353, 2.132, 2.015, 1.943, 1.895, 1.860, 1.833, 1.812, 1.796, 1.782,
       1.771, 1.761, 1.753, 1.746, 1.740, 1.734, 1.729]
def load(which, s):
    return json.load(open(f"{work}/{which}-{s}/summary.json"))
R = {s: load("reference", s) for s in seeds}
V = {s: load("variant", s) for s in seeds}
print(f"{len(seeds)} fillings of {R[seeds[0]]['n_particles']} cones; reference '{ref_opts}' "
      f"(dt {R[seeds[0]]['dt_s']:.3g} s), variant '{var_opts}' (dt {V[seeds[0]]['dt_s']:.3g} s)")
print("| observable | reference | variant | variant − reference | bound |d̄| + t se |")
print("|---|---|---|---|---|")
rows = [("angle_deg", "four-view angle (°)", lambda x: x["angle_deg"]),
        ("angle_height_base_deg", "height/base angle (°)", lambda x: x["angle_height_base_deg"]),
        ("bpd0", "porosity, box at the axis", lambda x: x["bpd"][0]),
        ("porosity_mean", "porosity, mean of the boxes", lambda x: x["porosity_mean"]),
        ("coordination_mean", "coordination number", lambda x: x["coordination_mean"])]
for key, label, get in rows:
    d = [get(V[s]) - get(R[s]) for s in seeds]
    m, se = st.mean(d), st.stdev(d) / math.sqrt(len(d))
    bound = abs(m) + t95[len(d) - 2] * se
    print(f"| {label} | {st.mean(get(R[s]) for s in seeds):.3f} | "
          f"{st.mean(get(V[s]) for s in seeds):.3f} | {m:+.3f} ± {se:.3f} | {bound:.3f} |")
steps = st.mean(R[s]["steps"] / V[s]["steps"] for s in seeds)
wall = st.mean(R[s]["wall_s"] / V[s]["wall_s"] for s in seeds)
print(f"steps reference / variant {steps:.2f}; wall time reference / variant {wall:.2f} "
      f"(reference {st.mean(R[s]['wall_s'] for s in seeds):.0f} s, variant "
      f"{st.mean(V[s]['wall_s'] for s in seeds):.0f} s per heap, one thread)")
EOF
