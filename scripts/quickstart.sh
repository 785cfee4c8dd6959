#!/usr/bin/env bash
# Set up, then turn the sample photos into face assets with the shipped model, through the
# Blender extension's batch entry (bpy module): per person a .blend (packed images), a .glb,
# an .obj/.mtl with textures, an .fbx, and a report.json/.csv, under out/quickstart/; each holds the
# face relief and the full head (docs/head.md).
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
export BLENDER_USER_RESOURCES="${BLENDER_USER_RESOURCES:-$(mktemp -d)}"
# out/quickstart is this script's own folder: re-running the quickstart replaces it.
python -m lap_blender_addon.batch samples out/quickstart --overwrite --asset both "$@"
echo "quickstart: results in out/quickstart/ (see report.json)"
