#!/usr/bin/env bash
# Create .venv at the repo root (if missing) and install mars-skills with its dev tools into it.
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PYTHON:-python3}
if [ ! -x .venv/bin/python ]; then
  "$PY" -c 'import sys; assert sys.version_info >= (3, 11), "mars-skills needs Python 3.11 or newer"'
  "$PY" -m venv .venv
fi
if ! .venv/bin/python -c 'import mars_skills, pytest, ruff' 2>/dev/null || [ pyproject.toml -nt .venv/.installed ]; then
  .venv/bin/python -m pip install --quiet --upgrade pip
  .venv/bin/python -m pip install --quiet -e '.[dev]'
  touch .venv/.installed
fi
