#!/usr/bin/env bash
# Type-check the packages an edge device and a firmware engineer run: core, runtime, export, firmware_link.
# The repository maps top-level folders to subpackages of `wheelintent` (pyproject.toml package-dir);
# mypy reads a source tree, so this builds that mapping as a tree of symlinks and checks it.
#   bash scripts/typecheck.sh        (needs the dev extras: bash scripts/setup.sh --dev)
set -euo pipefail
cd "$(dirname "$0")/.."
root=$(pwd)
tree=$(mktemp -d)
trap 'rm -rf "$tree"' EXIT
mkdir "$tree/wheelintent"
for f in wheelintent/*.py; do ln -s "$root/$f" "$tree/wheelintent/"; done
for d in core runtime export firmware_link dataset synth training models; do ln -s "$root/$d" "$tree/wheelintent/$d"; done
cd "$tree"
exec "$root/.venv/bin/python" -m mypy --config-file "$root/pyproject.toml" \
  -p wheelintent.core -p wheelintent.runtime -p wheelintent.export -p wheelintent.firmware_link
