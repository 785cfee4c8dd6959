#!/usr/bin/env bash
# Install LAP Face and everything its tests need, on a fresh machine (Python 3.11).
# torch is pinned to the 2.13.0 CPU wheel; bpy 5.0.1 pins numpy<2.
set -euo pipefail
cd "$(dirname "$0")/.."
python -m pip install --quiet --disable-pip-version-check -e ".[blender,test]"
