#!/usr/bin/env bash
# Regenerates the shipped example session from its truth specifications (seeded: the same
# media come out for the same build). Usage: datasets/make-example-session.sh [path/to/burdencal]
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
bin="${1:-$here/../build/cli/burdencal}"
cd "$here/example-session"
for spec in specs/*.json; do
  name="$(basename "$spec" .json)"
  "$bin" synth "${name%%-*}" --truth "$spec" --out "$name"
done
# Heaps from our DEM (specs/dem/*.json: the hidden card, the experiment, the filling seed): the
# experiment of manifest.json simulated by `sim heap --session`, its 0° side view the photo.
for spec in specs/dem/*.json; do
  name="$(basename "$spec" .json)"
  tmp="$(mktemp -d)"
  python3 -c "import json,sys; json.dump(json.load(open(sys.argv[1]))['card'], open(sys.argv[2], 'w'))" \
    "$spec" "$tmp/card.json"
  exp="$(python3 -c "import json,sys; print(json.load(open(sys.argv[1]))['experiment'])" "$spec")"
  seed="$(python3 -c "import json,sys; print(json.load(open(sys.argv[1]))['seed'])" "$spec")"
  "$bin" sim heap --params "$tmp/card.json" --session . --experiment "$exp" --seed "$seed" \
    --threads 2 --out "$tmp/sim" > /dev/null
  mkdir -p "$name"
  cp "$tmp/sim/side_view.png" "$name/heap.png"
  cp "$spec" "$name/truth.json"
  # A spec with `beakers_u` also gives the heap's bottom porosity as a lab's beakers read it
  # (thesis §4.1.2): the mean of the DEM heap's five bottom boxes plus a seeded drainage error of
  # sd beakers_u, written into the manifest's experiment (`porosity`).
  python3 - "$spec" "$tmp/sim/summary.json" manifest.json <<'PY'
import json, random, sys
spec, summary = json.load(open(sys.argv[1])), json.load(open(sys.argv[2]))
manifest = json.load(open(sys.argv[3]))
for e in manifest["experiments"]:
    if e["id"] != spec["experiment"]:
        continue
    if "beakers_u" in spec:
        rng = random.Random(spec["seed"])
        u = spec["beakers_u"]
        e["porosity"] = {"value": round(summary["porosity_mean"] + rng.gauss(0, u), 4), "u": u}
    else:
        e.pop("porosity", None)
open(sys.argv[3], "w").write(json.dumps(manifest, indent=1) + "\n")
PY
  rm -rf "$tmp"
done
# The run database the main job reuses (documented in README.md): the fit of `burdencal run`.
rm -f runs.h5
"$bin" fit . --out "$(mktemp -d)" --db runs.h5 --threads 2 > /dev/null
