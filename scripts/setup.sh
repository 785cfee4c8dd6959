#!/usr/bin/env bash
# Install LAP Face and everything its tests need, on a fresh machine (Python 3.11).
# torch is pinned to the 2.13.0 CPU wheel; bpy 5.0.1 pins numpy<2.
set -euo pipefail
cd "$(dirname "$0")/.."
PIP="python -m pip install --quiet --disable-pip-version-check"
$PIP -e ".[blender,test]"
# MediaPipe 0.10.21 is a required part of the install: it finds and frames the face and gives the
# landmark prior (its face detector and FaceMesh models ship in the wheel).  Its declared
# requirements would replace opencv-python-headless with opencv-contrib and pull jax, so it is
# installed without them; the few it really imports are lap-face's own dependencies (pyproject.toml).
$PIP --no-deps "mediapipe==0.10.21"
python -c "import mediapipe" || { echo "setup: mediapipe 0.10.21 does not import" >&2; exit 1; }
