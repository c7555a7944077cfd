#!/usr/bin/env bash
# The validate target of issue #13 as a benchmark: a card calibrated by `burdencal fit` on our
# DEM reproduces the measured heap angle in LIGGGHTS within 1°, claimed with its one-sided 95 %
# bound. Photos of our DEM's heaps of N pellet spheres at a hidden rolling friction are fitted
# from an empty run database (bench/heap-fit-identity.sh, same environment), then the fitted
# card runs in Debian's LIGGGHTS on SEEDS fillings of the same condition (`burdencal validate
# --np NP`). Prints one JSON line: the fit, and the condition's pooled figures from
# validate.json (`conditions`: the photos' mean and u, LIGGGHTS's mean and se, the bound).
# Usage: bench/validate-target.sh [path/to/burdencal] [work dir]
#   environment: N (2000), PHOTOS (20), MU_R (0.25), SEEDS (20), NP (2), THREADS (2),
#   FIRST_SEED (900), REUSE_FIT (0; 1: keep the work dir's identity.json and fit/)
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
bin="$(realpath "${1:-build/cli/burdencal}")"
work="$(realpath -m "${2:-$(mktemp -d)}")"
seeds="${SEEDS:-20}" np="${NP:-2}" threads="${THREADS:-2}"
mkdir -p "$work"
[ "${REUSE_FIT:-0}" = 1 ] && [ -s "$work/identity.json" ] ||
  N="${N:-2000}" PHOTOS="${PHOTOS:-20}" MU_R="${MU_R:-0.25}" THREADS="$threads" \
  FIRST_SEED="${FIRST_SEED:-900}" "$here/heap-fit-identity.sh" "$bin" "$work" > "$work/identity.json"
t0=$(date +%s.%N)
rm -rf "$work/validate"
"$bin" validate "$work/fit/card.json" --session "$work/session" --seeds "$seeds" --np "$np" \
  --threads "$threads" --out "$work/validate" > "$work/validate.log" 2>&1
t1=$(date +%s.%N)
python3 - "$work" "$t0" "$t1" <<'PY'
import json, sys
work, t0, t1 = sys.argv[1], float(sys.argv[2]), float(sys.argv[3])
fit = json.load(open(f"{work}/identity.json"))
v = json.load(open(f"{work}/validate/validate.json"))
c = v["conditions"][0]
photo_bounds = [h["residual_liggghts_bound_deg"] for h in v["heaps"]]
print(json.dumps({
    "fit": {k: fit[k] for k in ("n_particles", "photos", "truth_mu_r", "fit_mu_r", "fit_u",
                                "status", "n_dem_runs", "fit_wall_s")},
    "condition": c,
    "ours_deg": v["heaps"][0]["angle_ours_deg"],
    "liggghts_minus_ours_deg": v["heaps"][0]["liggghts_minus_ours_deg"],
    "liggghts_minus_ours_se_deg": v["heaps"][0]["liggghts_minus_ours_se_deg"],
    "photo_bounds_deg": [min(photo_bounds), max(photo_bounds)],
    "validate_wall_s": round(t1 - t0, 1)}))
PY
