"""The only place where LAP Face arrays become Blender data.

One reconstruction becomes one new collection (never touching what is already in the file):

* a mesh object: the displaced depth grid (attribute API), background cut by the face mask, UV map,
  smooth shading, in the world frame of :mod:`.geometry` (face at the origin looking along -Y);
* a material: Principled BSDF with the albedo texture (from the photos by default, see
  ``lap_model.phototexture``; optionally a tangent-space normal map); the mesh carries a
  ``lap_feather`` point attribute (1 inside the face, 0 on the oval rim);
* a sun shining along the predicted light direction, strength pi * diffuse (Cycles: a sun of strength
  E lights a white diffuse surface facing it to E / pi), and a world whose uniform background of
  strength ``ambient`` gives the ambient term;
* a camera at the predicted viewpoint with the model's field of view: rendering a square image from it
  reproduces the photo crop's framing (the crop is its viewport background image);
* the model's re-rendering, the photo crop and the face mask as packed images, referenced from the
  collection's custom properties, for the re-render check.

Each datablock has its builder in :mod:`.builders`; this module composes them.  Images are packed
into the .blend.  :func:`build_reconstruction` is atomic: if anything fails, every
datablock it made is removed and the scene's camera, world and resolution are restored.
"""

from __future__ import annotations

from pathlib import Path

import bpy
import numpy as np

from . import geometry, keys
from .builders.camera import camera_object
from .builders.collection import Parts, new_collection, store_keys
from .builders.head import head_object
from .builders.images import image_from_array, image_to_array
from .builders.light import sun_object
from .builders.material import face_material
from .builders.mesh import face_mesh, face_object
from .builders.world import ambient_world
from .properties import join_warnings

__all__ = [
    "build_reconstruction", "image_to_array", "lap_collections", "reconstruction_images", "remove_datablock",
    "remove_reconstruction", "unique_name",
]  # fmt: skip


def unique_name(base: str) -> str:
    """``base``, or ``base.001``... free among collections (each reconstruction gets its own)."""
    if base not in bpy.data.collections:
        return base
    i = 1
    while f"{base}.{i:03d}" in bpy.data.collections:
        i += 1
    return f"{base}.{i:03d}"


def build_reconstruction(scene: bpy.types.Scene, computed) -> bpy.types.Collection:
    """Build one :class:`..api.Computed` as a new collection in ``scene``.  Main thread only."""
    created: list = []
    previous = (
        scene.camera,
        scene.world,
        scene.render.resolution_x,
        scene.render.resolution_y,
        scene.render.resolution_percentage,
    )
    world_fake_user = scene.world.use_fake_user if scene.world is not None else None
    try:
        return _build(scene, computed, created)
    except BaseException:
        scene.camera, scene.world = previous[0], previous[1]
        if previous[1] is not None:
            previous[1].use_fake_user = world_fake_user
        (scene.render.resolution_x, scene.render.resolution_y, scene.render.resolution_percentage) = previous[
            2:
        ]
        for datablock in reversed(created):
            remove_datablock(datablock)
        raise


def remove_datablock(datablock) -> None:
    """Delete one datablock this add-on made (scene, object, mesh, material, image, light, camera, world,
    collection); one already gone is ignored."""
    kinds = (
        (bpy.types.Scene, bpy.data.scenes),
        (bpy.types.Object, bpy.data.objects),
        (bpy.types.Mesh, bpy.data.meshes),
        (bpy.types.Material, bpy.data.materials),
        (bpy.types.Image, bpy.data.images),
        (bpy.types.Light, bpy.data.lights),
        (bpy.types.Camera, bpy.data.cameras),
        (bpy.types.World, bpy.data.worlds),
        (bpy.types.Collection, bpy.data.collections),
    )
    for kind, collection in kinds:  # isinstance: a sun's data is a SunLight, a subclass of Light
        if isinstance(datablock, kind):
            try:
                collection.remove(datablock)
            except (ReferenceError, RuntimeError):
                pass
            return


def remove_reconstruction(coll: bpy.types.Collection) -> None:
    """Delete a collection :func:`build_reconstruction` made and every datablock it made: its objects
    (face, sun, camera) and their data, the face's material, its images and its world (a scene lit by
    that world is left without one, as a scene whose camera is removed).  A mesh, material or image the
    artist also uses elsewhere is kept; nothing is left behind as an orphan for the file to carry."""
    objects = _objects(coll)
    materials = [m for o in objects if o.type == "MESH" for m in o.data.materials if m is not None]
    images = reconstruction_images(coll)
    world, name = coll.get(keys.WORLD), coll.name
    remove_datablock(coll)  # first: its custom properties count as users of the images and objects
    for obj in objects:
        data = obj.data
        remove_datablock(obj)
        _remove_unused(data)
    for datablock in (*materials, *images):  # materials first: their image nodes are users of the images
        _remove_unused(datablock)
    if world is not None:
        remove_datablock(world)
    for scene in bpy.data.scenes:
        settings = getattr(scene, "lap", None)
        if settings is not None and settings.last_collection == name:
            settings.last_collection = ""


def _objects(coll: bpy.types.Collection) -> list[bpy.types.Object]:
    """The objects a reconstruction made: the face (or the head in its place), the head beside it, the
    sun and the camera, once each."""
    objects = [coll.get(k) for k in (keys.FACE_OBJECT, keys.HEAD_OBJECT, keys.SUN, keys.CAMERA)]
    return list({o.name: o for o in objects if o is not None}.values())


def reconstruction_images(coll: bpy.types.Collection) -> list[bpy.types.Image]:
    """Every image a reconstruction refers to: its custom properties' and its meshes' materials', once
    each (the face's and the full head's)."""
    kinds = (keys.ALBEDO, keys.HEAD_ALBEDO, keys.HEAD_EYES, keys.RERENDER, keys.PHOTO_CROP, keys.MASK_VIEW,
             keys.NORMAL_OBJECT)  # fmt: skip
    images = [coll.get(k) for k in kinds]
    meshes = [o for o in _objects(coll) if o.type == "MESH" and o.data is not None]
    materials = [m for o in meshes for m in o.data.materials if m is not None]
    images += [
        n.image for m in materials if m.node_tree is not None for n in m.node_tree.nodes
        if n.type == "TEX_IMAGE" and n.image is not None
    ]  # fmt: skip
    return list({img.name: img for img in images if isinstance(img, bpy.types.Image)}.values())


def _remove_unused(datablock) -> None:
    """Remove ``datablock`` when nothing uses it any more (a fake user aside: the artist kept it)."""
    try:
        unused = datablock is not None and datablock.users == 0
    except ReferenceError:  # already removed (an image listed twice)
        return
    if unused:
        remove_datablock(datablock)


def _build(scene, computed, created: list) -> bpy.types.Collection:
    """Every datablock of one reconstruction, then (only then) the scene's links and settings."""
    rec, request = computed.reconstruction, computed.request
    scale = float(computed.scale)
    name = unique_name(request.name)
    coll = new_collection(name, created)
    asset = getattr(request, "asset", "face")
    face, albedo = _face(name, computed, created) if asset != "head" else (None, None)
    has_head = getattr(computed, "head", None) is not None
    head, head_albedo, head_eyes = _head(name, computed, created) if has_head else (None, None, None)
    sun = sun_object(f"{name} sun", rec.light, float(rec.rot_center_depth) * scale, created)
    new_world = ambient_world(f"{name} world", rec.light.ambient, created)
    crop = image_from_array(f"{name} photo crop", rec.image, non_color=False, created=created)
    cam = camera_object(f"{name} camera", rec, scale, crop, created)
    parts = Parts(
        face=face or head, camera=cam, sun=sun, world=new_world, albedo=albedo or head_albedo,
        photo_crop=crop, **_check_images(name, rec, created),
    )  # fmt: skip
    store_keys(coll, parts, computed)
    _store_head(coll, head, head_albedo, head_eyes, asset)
    _link(scene, coll, new_world, cam, request, rec.resolution)
    _store_results(scene, computed, name)
    return coll


def _face(name: str, computed, created: list):
    """The face object (mesh in the world frame, its material) and its albedo image."""
    rec, arrays, request = computed.reconstruction, computed.mesh, computed.request
    rot_center = float(rec.rot_center_depth) * float(computed.scale)  # in mesh units
    me = face_mesh(f"{name} mesh", arrays, geometry.model_to_world(arrays.vertices, rot_center), created)
    texture = getattr(rec, "texture", None)
    texture = rec.albedo if texture is None else texture  # the photo texture, else the network's albedo
    albedo = image_from_array(f"{name} albedo", texture, non_color=False, created=created)
    normal_img = None
    if request.normal_map:
        normal_map = geometry.tangent_normal_map(rec.depth, rec.normal, rec.fov_deg, request.step)
        normal_img = image_from_array(f"{name} normal", normal_map, non_color=True, created=created)
    mat = face_material(f"{name} material", albedo, normal_img, created)
    return face_object(f"{name} face", me, mat, created), albedo


def _head(name: str, computed, created: list):
    """The full head object (world frame, shape keys at the requested expression) and its skin atlas."""
    head, rec = computed.head, computed.reconstruction
    rot_center = float(rec.rot_center_depth) * float(computed.scale)
    world = geometry.model_to_world(head.vertices, rot_center)
    deltas = geometry.direction_to_world_many(head.shape_key_deltas)
    atlas = head.texture if head.texture is not None else np.full((8, 16, 3), 0.6, np.float32)
    albedo = image_from_array(f"{name} head albedo", atlas, non_color=False, created=created)
    eyes = None
    if head.eye_texture is not None:
        eyes = image_from_array(f"{name} head eyes", head.eye_texture, non_color=False, created=created)
    expression = getattr(computed.request, "head_expression", "PHOTO")
    obj = head_object(f"{name} head", head, world, deltas, albedo, expression, created, eyes)
    return obj, albedo, eyes


def _store_head(coll, head, head_albedo, head_eyes, asset: str) -> None:
    coll[keys.ASSET] = asset
    if head is None:
        return
    if head.name not in coll.objects:
        coll.objects.link(head)
    coll[keys.HEAD_OBJECT] = head
    coll[keys.HEAD_ALBEDO] = head_albedo
    if head_eyes is not None:
        coll[keys.HEAD_EYES] = head_eyes


def _check_images(name: str, rec, created: list) -> dict:
    """What the model itself saw and re-rendered, for the re-render check."""
    rerender = image_from_array(f"{name} model rerender", rec.rerender, non_color=False, created=created)
    # the face in the photo's view: where the (face-prior-cut) mesh is, so the check compares like with like
    face_view = rec.face_mask_view if rec.face_mask_view is not None else rec.mask_view
    mask = np.asarray(face_view, dtype=np.float32)
    mask_img = image_from_array(f"{name} face mask", mask, non_color=True, created=created)
    surface_normal = getattr(rec, "texture_normal", None)  # the smooth surface the texture lies on
    normals = geometry.direction_to_world_many(rec.normal if surface_normal is None else surface_normal)
    normal_img = image_from_array(
        f"{name} model normals", (normals + 1.0) / 2.0, non_color=True, created=created
    )
    return {"rerender": rerender, "mask_view": mask_img, "normal_object": normal_img}


def _link(scene, coll, new_world, cam, request, resolution: int) -> None:
    """Link ``coll`` into ``scene``, then the optional world and camera (the last step: nothing of the
    scene changes before every datablock exists)."""
    scene.collection.children.link(coll)
    if request.set_world:
        if scene.world is not None and scene.world.users <= 1:
            scene.world.use_fake_user = True  # the artist's world stays in the file
        scene.world = new_world
    if request.set_camera:
        scene.camera = cam
        side = max(512, int(resolution))
        scene.render.resolution_x = scene.render.resolution_y = side
        scene.render.resolution_percentage = 100


def _store_results(scene, computed, name: str) -> None:
    """Per-photo aggregation weight, crop and warnings into ``scene.lap`` (matched by file path)."""
    rec, request = computed.reconstruction, computed.request
    settings = getattr(scene, "lap", None)
    if settings is None:
        return
    by_path = {}
    for i, p in enumerate(request.photos):
        by_path.setdefault(_norm(p), i)
    for photo in settings.photos:
        i = by_path.get(_norm(bpy.path.abspath(photo.filepath)))
        if i is None or i >= len(rec.crops):
            photo.has_result = False
            continue
        crop = rec.crops[i]
        photo.has_result = True
        photo.weight = float(rec.photo_weights[i]) if i < len(rec.photo_weights) else 0.0
        photo.crop_box = tuple(int(x) for x in crop.box)
        photo.detected = bool(crop.detected)
        photo.warnings = join_warnings(crop.warnings)
    settings.last_collection = name
    settings.warnings = join_warnings(rec.warnings)


def _norm(path: str) -> str:
    try:
        return str(Path(path).resolve())
    except OSError:
        return str(path)


def lap_collections(scene=None) -> list[bpy.types.Collection]:
    """The collections LAP Face built (in ``scene`` when given), oldest first."""
    colls = [c for c in bpy.data.collections if keys.is_reconstruction(c)]
    if scene is not None:
        in_scene = set(c.name for c in scene.collection.children_recursive)
        colls = [c for c in colls if c.name in in_scene]
    return colls
