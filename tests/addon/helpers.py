"""Small helpers shared by the add-on tests."""

from __future__ import annotations

import os

import bpy


def add_photo(path: str, scene=None):
    scene = scene or bpy.context.scene
    photo = scene.lap.photos.add()
    photo.name = os.path.basename(path)
    photo.filepath = path
    return photo


def datablock_names() -> dict[str, set[str]]:
    """Names of every datablock kind a reconstruction could create or change."""
    kinds = (
        "collections",
        "objects",
        "meshes",
        "materials",
        "images",
        "lights",
        "cameras",
        "worlds",
        "scenes",
    )
    return {k: {d.name for d in getattr(bpy.data, k)} for k in kinds}
