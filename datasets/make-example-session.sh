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
