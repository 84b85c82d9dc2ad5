#!/usr/bin/env bash
# The whole check, exactly as CI runs it: lint, format check, type check, tests.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
# the optional Ray and Rerun extras, so their tests run for real (the demo does not need them)
if ! .venv/bin/python -c 'import ray, rerun' 2>/dev/null; then
  .venv/bin/python -m pip install --quiet -e '.[dev,ray,rerun]'
fi
.venv/bin/ruff check src tests
.venv/bin/ruff format --check src tests
.venv/bin/mypy
.venv/bin/python -m pytest -q "$@"
