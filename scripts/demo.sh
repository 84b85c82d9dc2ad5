#!/usr/bin/env bash
# The main job: set up .venv, then render the default scene and say where the pictures are.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
exec .venv/bin/mars sim render --scene tabletop --seed 0 --out runs/first-render "$@"
