#!/usr/bin/env bash
# Set up, then run the whole test suite (model and Blender add-on).
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
export BLENDER_USER_RESOURCES="${BLENDER_USER_RESOURCES:-$(mktemp -d)}"
python -m pytest -q -m "not gpu" tests "$@"
