#!/usr/bin/env bash
# Install LAP Face and everything its tests need, on a fresh machine (Python 3.11).
# torch is pinned to the 2.13.0 CPU wheel; bpy 5.0.1 pins numpy<2.
set -euo pipefail
cd "$(dirname "$0")/.."
PIP="python -m pip install --quiet --disable-pip-version-check"
$PIP -e ".[blender,test]"
# MediaPipe 0.10.21 bundles its FaceMesh model (region masks for real photo collections).  Its
# declared requirements would replace opencv-python-headless with opencv-contrib and pull jax, so it
# is installed without them, with the few it really imports.
$PIP --no-deps "mediapipe==0.10.21"
$PIP "protobuf>=4.25.3,<5" absl-py flatbuffers attrs
