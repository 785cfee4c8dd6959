"""The reconstruction's collection and the custom properties the readers use (keys in :mod:`..keys`)."""

from __future__ import annotations

from dataclasses import dataclass

import bpy

from .. import keys


@dataclass(frozen=True)
class Parts:
    """The datablocks one reconstruction is made of, as the collection refers to them."""

    face: bpy.types.Object
    camera: bpy.types.Object
    sun: bpy.types.Object
    world: bpy.types.World
    albedo: bpy.types.Image
    rerender: bpy.types.Image
    photo_crop: bpy.types.Image
    mask_view: bpy.types.Image
    normal_object: bpy.types.Image


def new_collection(name: str, created: list) -> bpy.types.Collection:
    coll = bpy.data.collections.new(name)
    created.append(coll)
    return coll


def store_keys(coll: bpy.types.Collection, parts: Parts, computed) -> None:
    """Link the objects and write every key the re-render check, export, operators and panel read."""
    rec, request = computed.reconstruction, computed.request
    for obj in (parts.face, parts.sun, parts.camera):
        coll.objects.link(obj)
    coll[keys.MARKER] = 1
    coll[keys.NORMAL_OBJECT] = parts.normal_object
    coll[keys.FACE_OBJECT] = parts.face
    coll[keys.CAMERA] = parts.camera
    coll[keys.SUN] = parts.sun
    coll[keys.WORLD] = parts.world
    coll[keys.ALBEDO] = parts.albedo
    coll[keys.RERENDER] = parts.rerender
    coll[keys.PHOTO_CROP] = parts.photo_crop
    coll[keys.MASK_VIEW] = parts.mask_view
    coll[keys.RESOLUTION] = int(rec.resolution)
    coll[keys.TEXTURE_SOURCE] = str(getattr(rec, "texture_source", "model"))
    coll[keys.FOV_DEG] = float(rec.fov_deg)
    coll[keys.AMBIENT] = float(rec.light.ambient)
    coll[keys.DIFFUSE] = float(rec.light.diffuse)
    coll[keys.LIGHT_DIRECTION] = [float(x) for x in rec.light.direction]
    coll[keys.ROTATION_DEG] = [float(x) for x in rec.view.rotation_deg]
    coll[keys.TRANSLATION] = [float(x) for x in rec.view.translation]
    coll[keys.MESH_SCALE] = float(computed.scale)
    coll[keys.MODEL_ID] = str(rec.model_id)
    coll[keys.MODEL_VERSION] = str(rec.model_version)
    coll[keys.TARGET_PHOTO] = str(request.photos[request.target]) if request.photos else ""
