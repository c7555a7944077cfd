#!/usr/bin/env bash
# The thesis-size heap-fit identity benchmark of issue #11: photos of our own DEM's heaps of N
# pellet spheres (default 5000, the thesis's count) at a hidden rolling friction are fitted by
# `burdencal fit` from an empty run database, on 2 threads. Prints one JSON line: the truth, the
# fitted mu_r with u, the bound |fit - truth| + 1.645 u, DEM runs, the fit's status and verified
# angle, and wall times (photos, fit). The CI identity test uses 1000-sphere heaps; this script
# is the benchmark behind the closing note's numbers.
# Usage: bench/heap-fit-identity.sh [path/to/burdencal] [work dir]
#   environment: N (5000), PHOTOS (6), MU_R (0.25), THREADS (2), FIRST_SEED (800)
# Photos already in the work dir are reused; the fit always starts from an empty database.
set -euo pipefail
bin="$(realpath "${1:-build/cli/burdencal}")"
work="${2:-$(mktemp -d)}"
n="${N:-5000}" photos="${PHOTOS:-6}" mu_r="${MU_R:-0.25}" threads="${THREADS:-2}"
first_seed="${FIRST_SEED:-800}"
mkdir -p "$work/session"
cd "$work"
# The session: 14 mm pellets on steel, mu_s and e known, the pellet-pellet mu_r free (the
# default), PHOTOS repeats of one heap of N spheres; the hidden card differs only in mu_r.
python3 - "$n" "$photos" "$mu_r" <<'EOF'
import json, sys
n, photos, mu_r = int(sys.argv[1]), int(sys.argv[2]), float(sys.argv[3])
materials = {
    "pellet": {"density_kgm3": 3990, "youngs_modulus_pa": 5e7, "poisson_ratio": 0.24,
               "shape": {"kind": "sphere", "diameter_m": 0.014}},
    "steel": {"density_kgm3": 7850, "youngs_modulus_pa": 5e7, "poisson_ratio": 0.3}}
known = {"pellet-pellet": {"static_friction": 0.4, "restitution": 0.42},
         "pellet-steel": {"static_friction": 0.36, "rolling_friction": 0.1, "restitution": 0.5}}
experiments = [{"id": f"heap/pellet-{k + 1:02d}", "type": "heap",
                "media": f"heap-{k + 1:02d}/heap.png", "mm_per_px": 14.0 / 12,
                "material": "pellet", "surface": "steel", "n_particles": n}
               for k in range(photos)]
json.dump({"format": "burdencal.session/1", "name": f"identity-{n}",
           "materials": materials, "known": known, "experiments": experiments,
           "fit": {"bounds": {"pellet-pellet.rolling_friction": [0.0, 0.8]}}},
          open("session/manifest.json", "w"), indent=1)
pairs = {k: dict(v) for k, v in known.items()}
pairs["pellet-pellet"]["rolling_friction"] = mu_r
json.dump({"format": "burdencal.card/1", "materials": materials, "pairs": pairs},
          open("hidden-card.json", "w"), indent=1)
EOF
t0=$(date +%s.%N)
for k in $(seq 1 "$photos"); do
  id="$(printf 'heap/pellet-%02d' "$k")"
  # A photo already made (same work dir, same settings) is kept: rerun the fit alone.
  [ -f "session/$(printf 'heap-%02d' "$k")/heap.png" ] && continue
  "$bin" sim heap --params hidden-card.json --session session --experiment "$id" \
    --seed $((first_seed + k)) --threads "$threads" --out "sim-$k" > /dev/null
  mkdir -p "session/$(printf 'heap-%02d' "$k")"
  cp "sim-$k/side_view.png" "session/$(printf 'heap-%02d' "$k")/heap.png"
  echo "photo $k of $photos: $(python3 -c "import json; s=json.load(open('sim-$k/summary.json')); print(f\"{s['angle_deg']:.2f} deg, {s['wall_s']:.0f} s\")")" >&2
done
t1=$(date +%s.%N)
rc=0
rm -rf fit runs.h5  # the fit starts from an empty run database
"$bin" fit session --out fit --db runs.h5 --threads "$threads" > fit.log 2>&1 || rc=$?
t2=$(date +%s.%N)
python3 - "$mu_r" "$rc" "$t0" "$t1" "$t2" "$n" "$photos" <<'EOF'
import json, sys
mu_r, rc, t0, t1, t2, n, photos = float(sys.argv[1]), int(sys.argv[2]), *map(float, sys.argv[3:6]), int(sys.argv[6]), int(sys.argv[7])
f = json.load(open("fit/fit.json"))
p = f["params"]["pellet-pellet.rolling_friction"]
print(json.dumps({
    "n_particles": n, "photos": photos, "truth_mu_r": mu_r, "fit_mu_r": p["value"],
    "fit_u": p["u"], "bound": abs(p["value"] - mu_r) + 1.645 * p["u"],
    "status": f["status"], "exit": rc, "n_dem_runs": f["n_dem_runs"],
    "n_dem_runs_reused": f["n_dem_runs_reused"], "verified": f["verified"],
    "targets": f["targets"],
    "seed_noise_deg": f["seed_noise_deg"], "photos_wall_s": round(t1 - t0, 1),
    "fit_wall_s": round(t2 - t1, 1)}))
EOF
