"""Where the add-on may write: never into its own folder (extensions are replaced on upgrade and may be
read-only), but into Blender's per-extension user directory, or a temporary folder when LAP Face runs
from a checkout rather than as an installed extension.  Also which files count as photos: lap_model's
one list, asked for when needed (the add-on registers before lap_model is imported)."""

from __future__ import annotations

import os
import tempfile

import bpy

PACKAGE = __package__


def photo_extensions() -> tuple[str, ...]:
    """Every photo extension lap_model reads (``.jpg`` ... ``.heic``), lower case with the dot."""
    from lap_model.photo_files import PHOTO_EXTENSIONS

    return PHOTO_EXTENSIONS


def photo_problem(path) -> str | None:
    """Why ``path`` is not a photo lap_model reads (judged by ``stat`` and its name, never opened: a
    named pipe would block); None when it may be one."""
    from lap_model.photo_files import file_problem

    return file_problem(path)


def user_dir(sub: str) -> str:
    """A writable folder ``sub`` for caches and check renders (created)."""
    try:
        path = bpy.utils.extension_path_user(PACKAGE, path=sub, create=True)
    except (ValueError, RuntimeError, AttributeError):  # not installed as an extension
        path = os.path.join(tempfile.gettempdir(), "lap_face", sub)
        os.makedirs(path, exist_ok=True)
    return path
