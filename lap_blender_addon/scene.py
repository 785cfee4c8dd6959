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

Images are packed into the .blend.  :func:`build_reconstruction` is atomic: if anything fails, every
datablock it made is removed and the scene's camera, world and resolution are restored.
"""

from __future__ import annotations

import math
from pathlib import Path

import bpy
import numpy as np
from mathutils import Matrix, Vector

from . import geometry

MARKER = "lap_face"  # custom property on every collection LAP Face builds


def _image_from_array(name: str, array: np.ndarray, non_color: bool, created: list) -> bpy.types.Image:
    """A packed Blender image from an (H, W, 3) or (H, W) float array in [0, 1], row 0 at the top."""
    array = np.asarray(array, dtype=np.float32)
    if array.ndim == 2:
        array = np.repeat(array[..., None], 3, axis=-1)
    h, w = array.shape[:2]
    rgba = np.ones((h, w, 4), dtype=np.float32)
    rgba[..., :3] = np.clip(np.nan_to_num(array, nan=0.0), 0.0, 1.0)
    img = bpy.data.images.new(name, width=w, height=h, alpha=False)
    created.append(img)
    if non_color:
        img.colorspace_settings.name = "Non-Color"
    img.pixels.foreach_set(rgba[::-1].ravel())  # Blender stores rows bottom-up
    img.pack()
    return img


def image_to_array(img: bpy.types.Image) -> np.ndarray:
    """(H, W, 3) float32, row 0 at the top, from a Blender image (its stored values, no colour transform)."""
    w, h = img.size
    buf = np.empty(w * h * 4, dtype=np.float32)
    img.pixels.foreach_get(buf)
    return buf.reshape(h, w, 4)[::-1, :, :3].copy()


def _build_mesh(name: str, vertices: np.ndarray, quads: np.ndarray, uvs: np.ndarray) -> bpy.types.Mesh:
    me = bpy.data.meshes.new(name)
    n_faces = len(quads)
    me.vertices.add(len(vertices))
    me.loops.add(n_faces * 4)
    me.polygons.add(n_faces)
    me.attributes["position"].data.foreach_set("vector", vertices.astype(np.float32).ravel())
    me.attributes[".corner_vert"].data.foreach_set("value", quads.astype(np.int32).ravel())
    me.polygons.foreach_set("loop_start", np.arange(0, n_faces * 4, 4, dtype=np.int32))
    uv = me.uv_layers.new(name="UVMap")
    uv.data.foreach_set("uv", uvs[quads.ravel()].astype(np.float32).ravel())
    me.update(calc_edges=True)
    me.shade_smooth()
    return me


def _material(name: str, albedo: bpy.types.Image, normal: bpy.types.Image | None) -> bpy.types.Material:
    mat = bpy.data.materials.new(name)
    if mat.node_tree is None:  # Blender < 5.0 creates materials without nodes
        mat.use_nodes = True
    nodes, links = mat.node_tree.nodes, mat.node_tree.links
    nodes.clear()
    out = nodes.new("ShaderNodeOutputMaterial")
    out.location = (400, 0)
    bsdf = nodes.new("ShaderNodeBsdfPrincipled")
    bsdf.location = (100, 0)
    bsdf.inputs["Roughness"].default_value = 0.6
    bsdf.inputs["Specular IOR Level"].default_value = 0.25  # skin is a weak reflector; the albedo is diffuse
    tex = nodes.new("ShaderNodeTexImage")
    tex.name = tex.label = "LAP Albedo"
    tex.image = albedo
    tex.location = (-300, 100)
    links.new(tex.outputs["Color"], bsdf.inputs["Base Color"])
    if normal is not None:
        ntex = nodes.new("ShaderNodeTexImage")
        ntex.name = ntex.label = "LAP Normal"
        ntex.image = normal
        ntex.location = (-300, -250)
        nmap = nodes.new("ShaderNodeNormalMap")
        nmap.space = "TANGENT"
        nmap.uv_map = "UVMap"
        nmap.location = (-50, -250)
        links.new(ntex.outputs["Color"], nmap.inputs["Color"])
        links.new(nmap.outputs["Normal"], bsdf.inputs["Normal"])
    links.new(bsdf.outputs["BSDF"], out.inputs["Surface"])
    return mat


def _world(name: str, ambient: float) -> bpy.types.World:
    world = bpy.data.worlds.new(name)
    if world.node_tree is None:
        world.use_nodes = True
    nodes = world.node_tree.nodes
    bg = next((n for n in nodes if n.type == "BACKGROUND"), None)
    if bg is None:
        nodes.clear()
        out = nodes.new("ShaderNodeOutputWorld")
        bg = nodes.new("ShaderNodeBackground")
        world.node_tree.links.new(bg.outputs["Background"], out.inputs["Surface"])
    bg.inputs["Color"].default_value = (1.0, 1.0, 1.0, 1.0)
    bg.inputs["Strength"].default_value = float(ambient)
    world.color = (float(ambient),) * 3
    return world


def sun_rotation(direction_world) -> Matrix:
    """Rotation of a sun (shining along its local -Z) lit from ``direction_world`` (surface to light)."""
    return (-Vector(direction_world)).to_track_quat("-Z", "Y").to_matrix().to_4x4()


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


def _build(scene, computed, created: list) -> bpy.types.Collection:
    rec, mesh, request = computed.reconstruction, computed.mesh, computed.request
    scale = float(computed.scale)
    rot_center = float(rec.rot_center_depth) * scale  # in mesh units
    name = unique_name(request.name)

    coll = bpy.data.collections.new(name)
    created.append(coll)

    # Mesh and material.
    vertices = geometry.model_to_world(mesh.vertices, rot_center)
    me = _build_mesh(f"{name} mesh", vertices, np.asarray(mesh.quads), np.asarray(mesh.uvs))
    created.append(me)
    if getattr(mesh, "feather", None) is not None:  # 1 inside the face, 0 on the oval rim (for masking)
        feather = me.attributes.new("lap_feather", "FLOAT", "POINT")
        feather.data.foreach_set("value", np.asarray(mesh.feather, dtype=np.float32))
    texture = getattr(rec, "texture", None)
    texture = rec.albedo if texture is None else texture  # the photo texture, else the network's albedo
    albedo = _image_from_array(f"{name} albedo", texture, non_color=False, created=created)
    normal_img = None
    if request.normal_map:
        normal_map = geometry.tangent_normal_map(rec.depth, rec.normal, rec.fov_deg, request.step)
        normal_img = _image_from_array(f"{name} normal", normal_map, non_color=True, created=created)
    mat = _material(f"{name} material", albedo, normal_img)
    created.append(mat)
    me.materials.append(mat)
    face = bpy.data.objects.new(f"{name} face", me)
    created.append(face)
    coll.objects.link(face)

    # Light: a sun along the predicted direction; the world gives the ambient term.
    light_dir = geometry.direction_to_world(rec.light.direction)
    light_dir /= np.linalg.norm(light_dir)
    sun_data = bpy.data.lights.new(f"{name} sun", type="SUN")
    created.append(sun_data)
    sun_data.energy = math.pi * float(rec.light.diffuse)
    sun_data.angle = math.radians(0.5)
    sun = bpy.data.objects.new(f"{name} sun", sun_data)
    created.append(sun)
    sun.matrix_world = Matrix.Translation(Vector(light_dir) * (4.0 * rot_center)) @ sun_rotation(light_dir)
    coll.objects.link(sun)
    world = _world(f"{name} world", rec.light.ambient)
    created.append(world)

    # Camera at the predicted viewpoint.
    R = rec.resolution
    cam_data = bpy.data.cameras.new(f"{name} camera")
    created.append(cam_data)
    cam_data.lens_unit = "FOV"
    cam_data.sensor_fit = "VERTICAL"
    cam_data.angle = geometry.blender_fov(rec.fov_deg, R)
    cam_data.clip_start = max(1e-4, 0.01 * rot_center)
    cam_data.clip_end = 100.0 * rot_center
    crop_img = _image_from_array(f"{name} photo crop", rec.image, non_color=False, created=created)
    bg = cam_data.background_images.new()
    bg.image = crop_img
    bg.alpha = 0.5
    cam_data.show_background_images = True
    cam = bpy.data.objects.new(f"{name} camera", cam_data)
    created.append(cam)
    v = rec.view
    cam.matrix_world = Matrix(
        geometry.camera_matrix_world(v.rotation_deg, v.translation, rec.rot_center_depth, scale).tolist()
    )
    coll.objects.link(cam)

    # What the model itself saw and re-rendered, for the re-render check.
    rerender = _image_from_array(f"{name} model rerender", rec.rerender, non_color=False, created=created)
    # the face in the photo's view: where the (face-prior-cut) mesh is, so the check compares like with like
    face_view = rec.face_mask_view if rec.face_mask_view is not None else rec.mask_view
    mask_img = _image_from_array(
        f"{name} face mask", np.asarray(face_view, dtype=np.float32), non_color=True, created=created
    )

    surface_normal = getattr(rec, "texture_normal", None)  # the smooth surface the texture lies on
    normal_obj = geometry.direction_to_world_many(rec.normal if surface_normal is None else surface_normal)
    normal_obj_img = _image_from_array(
        f"{name} model normals", (normal_obj + 1.0) / 2.0, non_color=True, created=created
    )

    coll[MARKER] = 1
    coll["lap_normal_object"] = normal_obj_img
    coll["lap_face_object"] = face
    coll["lap_camera"] = cam
    coll["lap_sun"] = sun
    coll["lap_world"] = world
    coll["lap_albedo"] = albedo
    coll["lap_rerender"] = rerender
    coll["lap_photo_crop"] = crop_img
    coll["lap_mask_view"] = mask_img
    coll["lap_resolution"] = int(R)
    coll["lap_texture_source"] = str(getattr(rec, "texture_source", "model"))
    coll["lap_fov_deg"] = float(rec.fov_deg)
    coll["lap_ambient"] = float(rec.light.ambient)
    coll["lap_diffuse"] = float(rec.light.diffuse)
    coll["lap_light_direction"] = [float(x) for x in rec.light.direction]
    coll["lap_rotation_deg"] = [float(x) for x in v.rotation_deg]
    coll["lap_translation"] = [float(x) for x in v.translation]
    coll["lap_mesh_scale"] = scale
    coll["lap_model_id"] = str(rec.model_id)
    coll["lap_model_version"] = str(rec.model_version)
    coll["lap_target_photo"] = str(request.photos[request.target]) if request.photos else ""

    # Only now touch the scene: link, then optional camera / world.
    scene.collection.children.link(coll)
    if request.set_world:
        if scene.world is not None and scene.world.users <= 1:
            scene.world.use_fake_user = True  # the artist's world stays in the file
        scene.world = world
    if request.set_camera:
        scene.camera = cam
        side = max(512, R)
        scene.render.resolution_x = scene.render.resolution_y = side
        scene.render.resolution_percentage = 100
    _store_results(scene, computed, name)
    return coll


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
        photo.warnings = "; ".join(crop.warnings)
    settings.last_collection = name
    settings.warnings = "; ".join(rec.warnings)


def _norm(path: str) -> str:
    try:
        return str(Path(path).resolve())
    except OSError:
        return str(path)


def lap_collections(scene=None) -> list[bpy.types.Collection]:
    """The collections LAP Face built (in ``scene`` when given), oldest first."""
    colls = [c for c in bpy.data.collections if c.get(MARKER)]
    if scene is not None:
        in_scene = set(c.name for c in scene.collection.children_recursive)
        colls = [c for c in colls if c.name in in_scene]
    return colls
