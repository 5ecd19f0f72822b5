#!/usr/bin/env bash
# Set up the project's virtual environment (.venv) on a fresh machine. Idempotent.
#   scripts/setup.sh          base install: what an edge device needs (runtime, link, demo)
#   scripts/setup.sh --dev    base + training extras (torch==2.13.0 CPU, scikit-learn, ONNX export) + test tools
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PYTHON:-python3}
if [ ! -x .venv/bin/python ]; then
  "$PY" -m venv .venv
fi
.venv/bin/python -m pip install -q --upgrade pip "setuptools>=77" wheel
if [ "${1:-}" = "--dev" ]; then
  .venv/bin/python -m pip install -q -e '.[train,dev]'
else
  .venv/bin/python -m pip install -q -e .
fi
