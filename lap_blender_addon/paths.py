"""Where the add-on may write: never into its own folder (extensions are replaced on upgrade and may be
read-only), but into Blender's per-extension user directory, or a temporary folder when LAP Face runs
from a checkout rather than as an installed extension.  Also which files count as photos."""

from __future__ import annotations

import os
import tempfile

import bpy

PACKAGE = __package__
IMAGE_EXTENSIONS = (".jpg", ".jpeg", ".png", ".bmp", ".tif", ".tiff", ".webp")  # what counts as a photo


def user_dir(sub: str) -> str:
    """A writable folder ``sub`` for caches and check renders (created)."""
    try:
        path = bpy.utils.extension_path_user(PACKAGE, path=sub, create=True)
    except (ValueError, RuntimeError, AttributeError):  # not installed as an extension
        path = os.path.join(tempfile.gettempdir(), "lap_face", sub)
        os.makedirs(path, exist_ok=True)
    return path
