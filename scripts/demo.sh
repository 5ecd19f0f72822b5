#!/usr/bin/env bash
# Quick-start demo: set up, then run the main job on the shipped default bundle and data.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
exec .venv/bin/wheelintent demo "$@"
