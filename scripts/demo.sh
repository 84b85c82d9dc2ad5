#!/usr/bin/env bash
# The main job: set up .venv, then run MARS with the offline agents (no key, no network) on the
# paper's tabletop task "cup into basket" with the UR10, 3 trials, a fresh skill memory, and
# write the trace and its HTML report under runs/demo/.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
rm -rf runs/demo
.venv/bin/mars run "put the cup into the basket" --scene tabletop --robot ur10 \
  --task cup_in_basket --trials 3 --memory runs/demo/memory --out runs/demo/trace "$@"
.venv/bin/mars report runs/demo/trace
