"""Helpers shared by the operators (not an operator module)."""

from __future__ import annotations

import os
from pathlib import Path

import bpy

from lap_model.config import ReconstructOptions

from .. import keys
from .. import scene as scene_mod
from ..api import DEFAULT_NAME, Request
from ..preferences import get_prefs
from ..properties import DENSITY_STEPS


class SettingsError(Exception):
    """The panel's settings cannot run: the message says what to change."""


MODEL_PACKAGES = {
    "lap_model": "lap_model",
    "torch": "PyTorch",
    "cv2": "OpenCV",
    "PIL": "Pillow",
    "safetensors": "safetensors",
    "numpy": "NumPy",
}


def check_model_packages() -> None:
    """SettingsError unless lap_model and its dependencies can be imported (checked without importing)."""
    import importlib.util

    missing = [label for module, label in MODEL_PACKAGES.items() if importlib.util.find_spec(module) is None]
    if missing:
        raise SettingsError(
            f"LAP Face cannot find {', '.join(missing)} in this Blender's Python; install the LAP "
            f"Face package built for your platform (see docs/blender.md)"
        )


def request_from_settings(context, scene=None) -> Request:
    """A :class:`Request` from ``scene.lap`` and the preferences, or SettingsError saying what to fix."""
    check_model_packages()
    scene = scene or context.scene
    s = scene.lap
    if len(s.photos) == 0:
        raise SettingsError("Add at least one photo of the face first (Add Photos in the LAP panel)")
    paths = []
    missing = []
    for photo in s.photos:
        path = bpy.path.abspath(photo.filepath)
        if not path or not os.path.isfile(path):
            missing.append(photo.name or photo.filepath)
        paths.append(path)
    if missing:
        raise SettingsError(f"Photo file(s) not found: {', '.join(missing)}; remove them or fix their paths")
    if not 0 <= s.target_index < len(paths):
        raise SettingsError(
            f"The target photo (number {s.target_index + 1}) is not in the list of {len(paths)}; "
            f"tick the target of one photo"
        )
    prefs = get_prefs(context)
    device = prefs.default_device if s.device == "DEFAULT" else s.device
    check_device(device)
    if prefs.weights_path and not os.path.isfile(prefs.weights_path):
        raise SettingsError(
            f"The weights file set in the preferences does not exist: {prefs.weights_path}; "
            f"fix it or clear it to use the shipped model"
        )
    target_stem = Path(paths[s.target_index]).stem
    return Request(
        photos=tuple(paths),
        target=s.target_index,
        options=ReconstructOptions(
            resolution=int(s.resolution), detect=s.detect, refine_steps=s.refine_steps,
            collection_fit=s.collection_fit, texture=s.texture_source.lower(),
            texture_size=int(s.texture_size), texture_denoise=float(s.texture_denoise), device=device,
        ),
        step=DENSITY_STEPS[s.mesh_density],
        depth_scale=s.depth_scale,
        weights_path=prefs.weights_path,
        normal_map=s.normal_map,
        set_camera=s.set_camera,
        set_world=s.set_world,
        name=f"{DEFAULT_NAME} {target_stem}"[:60],
        asset=s.asset.lower(),
        head_expression=s.head_expression,
        head_detail=s.head_detail.lower(),
    )


def check_device(device: str) -> None:
    """SettingsError unless PyTorch can run on ``device`` (:func:`lap_model.reconstruct.check_device`)."""
    if device == "cpu":
        return
    from lap_model.errors import ConfigError
    from lap_model.reconstruct import check_device as check_model_device

    try:
        check_model_device(device)
    except ConfigError as exc:
        raise SettingsError(f"{exc}; in Blender: set Device to CPU") from None


def require_collection(operator, context, action: str) -> bpy.types.Collection | None:
    """``operator``'s target collection (its ``collection`` name, else as :func:`target_collection`), or
    None after reporting that there is no reconstruction to ``action``."""
    coll = target_collection(context, operator.collection)
    if coll is None:
        operator.report(
            {"ERROR"}, f"No LAP Face reconstruction to {action}: reconstruct a face first, or select one"
        )
    return coll


def target_collection(context, name: str = "") -> bpy.types.Collection | None:
    """The LAP collection an operator acts on: ``name``, else the active object's, else the last built."""
    if name:
        coll = bpy.data.collections.get(name)
        return coll if keys.is_reconstruction(coll) else None
    obj = context.active_object
    if obj is not None:
        for coll in obj.users_collection:
            if keys.is_reconstruction(coll):
                return coll
    last = bpy.data.collections.get(context.scene.lap.last_collection)
    if keys.is_reconstruction(last):
        return last
    colls = scene_mod.lap_collections(context.scene)
    return colls[-1] if colls else None
