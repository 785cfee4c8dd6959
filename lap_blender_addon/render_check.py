"""Re-render check: does the Blender scene reproduce what the model saw?

The collection's camera renders the face with Cycles (CPU) into a temporary scene, so the artist's
scene, objects and settings are never changed:

* the face mesh and camera are new objects that share the collection's mesh and camera data, the sun
  is a copy of the collection's sun without cast shadows, the world is the collection's world;
* every surface gets a Lambertian (diffuse-only) material whose colour is the albedo image read as
  raw values (a non-colour copy), and there are no light bounces, so Cycles computes
  ``albedo * (ambient + diffuse * max(0, n . l))``, the model's own image formation;
* the Standard view transform writes a 16-bit PNG; undoing its sRGB curve gives the model's values.

The render is compared in the face region (the model's ``mask_view``) with the model's own
re-rendering (``Reconstruction.rerender``) and with the photo crop the model saw, by SSIM and PSNR
(:mod:`.image_metrics`: ``lap_model.metrics`` when available, else the same formulas in numpy).  With
the photo texture (the default) the material is the de-lit photo, so the render should reproduce the
photo itself: the check then passes on SSIM >= ``PHOTO_SSIM_THRESHOLD`` against the photo.

``SSIM_THRESHOLD``: see docs/blender.md for why 0.8 against the model's re-rendering.
"""

from __future__ import annotations

import math
import os
import time
from dataclasses import dataclass

import bpy
import numpy as np

from . import keys
from . import scene as scene_mod
from .builders.images import linear_to_srgb, srgb_to_linear
from .image_metrics import erode, image_metrics
from .paths import user_dir

SSIM_THRESHOLD = 0.8  # against the model's own re-rendering, face region (docs/blender.md)
PHOTO_SSIM_THRESHOLD = 0.85  # against the photo crop, when the texture comes from the photos (issue 10)
DEFAULT_SAMPLES = 16


class RenderCheckError(Exception):
    """The collection cannot be checked (something it needs was deleted); the message says what."""


@dataclass(frozen=True)
class CheckResult:
    ssim_rerender: float
    psnr_rerender: float
    ssim_photo: float
    psnr_photo: float
    render: np.ndarray  # (R, R, 3) in the model's value space
    render_path: str
    mask_pixels: int
    seconds: float
    threshold: float = SSIM_THRESHOLD
    texture_source: str = "model"  # "photos": the material is the photo texture, so judge against the photo

    @property
    def passed(self) -> bool:
        if self.texture_source == "photos":
            return self.ssim_photo >= PHOTO_SSIM_THRESHOLD
        return self.ssim_rerender >= self.threshold

    def summary(self) -> str:
        against_photo = self.texture_source == "photos"
        verdict = "matches" if self.passed else "does NOT match"
        what = "the photo" if against_photo else "the model"
        needs = PHOTO_SSIM_THRESHOLD if against_photo else self.threshold
        return (
            f"Blender render {verdict} {what}: SSIM {self.ssim_photo:.3f}, PSNR {self.psnr_photo:.1f} dB "
            f"against the photo; SSIM {self.ssim_rerender:.3f}, PSNR {self.psnr_rerender:.1f} dB against "
            f"the model's re-rendering (needs SSIM {needs:.2f} against {what}; face region, "
            f"{self.mask_pixels} px)"
        )


# -- the render -------------------------------------------------------------------------------------


def _require(coll, key: str):
    value = coll.get(key)
    if value is None:
        raise RenderCheckError(
            f"'{coll.name}' has lost its {key[4:].replace('_', ' ')}; the check needs it, "
            f"reconstruct again to get a complete collection"
        )
    return value


def _lambertian_material(albedo_raw: bpy.types.Image | None, normals: bpy.types.Image | None, ambient: float,
                         colour=(1.0, 1.0, 1.0)):  # fmt: skip
    """albedo * (ambient + diffuse * max(0, n . l)): a Diffuse BSDF lit by the sun plus an unoccluded
    ambient term (an emission of albedo * ambient that lights nothing else), like the model's shading;
    with the model's normals (object space) as shading normals when available.  The albedo is the
    image ``albedo_raw``, or the plain ``colour`` without one (the head's eyes, teeth and gums)."""
    mat = bpy.data.materials.new("LAP check Lambertian")
    if mat.node_tree is None:
        mat.use_nodes = True
    mat.cycles.emission_sampling = "NONE"  # the ambient emission must not light other parts of the face
    nodes, links = mat.node_tree.nodes, mat.node_tree.links
    nodes.clear()
    out = nodes.new("ShaderNodeOutputMaterial")
    diffuse = nodes.new("ShaderNodeBsdfDiffuse")
    diffuse.inputs["Roughness"].default_value = 0.0  # pure Lambert
    if albedo_raw is not None:
        tex = nodes.new("ShaderNodeTexImage")
        tex.image = albedo_raw
        tex.interpolation = "Linear"
    else:
        tex = nodes.new("ShaderNodeRGB")
        tex.outputs["Color"].default_value = (*[float(c) for c in colour[:3]], 1.0)
    links.new(tex.outputs["Color"], diffuse.inputs["Color"])
    if normals is not None:
        ntex = nodes.new("ShaderNodeTexImage")
        ntex.image = normals
        ntex.interpolation = "Linear"
        nmap = nodes.new("ShaderNodeNormalMap")
        nmap.space = "OBJECT"
        links.new(ntex.outputs["Color"], nmap.inputs["Color"])
        links.new(nmap.outputs["Normal"], diffuse.inputs["Normal"])
    emission = nodes.new("ShaderNodeEmission")
    emission.inputs["Strength"].default_value = float(ambient)
    links.new(tex.outputs["Color"], emission.inputs["Color"])  # an RGB node's output is "Color" too
    add = nodes.new("ShaderNodeAddShader")
    links.new(diffuse.outputs["BSDF"], add.inputs[0])
    links.new(emission.outputs["Emission"], add.inputs[1])
    links.new(add.outputs["Shader"], out.inputs["Surface"])
    return mat


def world_ambient(world: bpy.types.World) -> float:
    """The ambient term a LAP world carries: its background strength times its (grey) colour."""
    if world.node_tree is not None:
        for node in world.node_tree.nodes:
            if node.type == "BACKGROUND":
                color = node.inputs["Color"].default_value
                return float(node.inputs["Strength"].default_value) * float(sum(color[:3]) / 3.0)
    return float(sum(world.color) / 3.0)


def turned_camera_matrix(matrix_world, yaw_deg: float):
    """The camera's world matrix turned by ``yaw_deg`` about the world's up axis through the origin
    (the face's rotation centre), so the face is seen from the side."""
    from mathutils import Matrix

    return Matrix.Rotation(math.radians(yaw_deg), 4, "Z") @ matrix_world


def render_collection(
    coll, samples: int = DEFAULT_SAMPLES, out_path: str | None = None, size: int | None = None,
    yaw_deg: float = 0.0,
) -> tuple[np.ndarray, str]:
    """Render ``coll``'s face from its camera as the model would shade it.  Returns ((S, S, 3) array in
    the model's value space, path of the PNG).  Leaves every existing datablock as it was.

    ``size``: the render's side S (default the reconstruction's R); ``yaw_deg`` turns the camera about
    the face (the identity check's side views)."""
    from lap_model.config import ReconstructOptions

    size = int(size or coll.get(keys.RESOLUTION, ReconstructOptions.resolution))
    out_path = out_path or os.path.join(user_dir("render_check"), f"{bpy.path.clean_name(coll.name)}.png")
    temp: list = []
    try:
        tmp_scene = check_scene(coll, yaw_deg, temp)
        _render_settings(tmp_scene, size, samples, out_path)
        had_result = "Render Result" in bpy.data.images
        bpy.ops.render.render(write_still=True, scene=tmp_scene.name)
        if not had_result and "Render Result" in bpy.data.images:
            temp.append(bpy.data.images["Render Result"])
        image = _read_png16(out_path)
    finally:
        for datablock in temp:
            scene_mod.remove_datablock(datablock)
    return srgb_to_linear(image).astype(np.float32), out_path


def check_scene(coll, yaw_deg: float, temp: list) -> bpy.types.Scene:
    """A temporary scene of new objects sharing the collection's mesh and camera data, a shadowless
    copy of its sun, and the Lambertian material as the view layer's override.  Every datablock it
    makes goes into ``temp``."""
    face, cam, sun = _require(coll, keys.FACE_OBJECT), _require(coll, keys.CAMERA), _require(coll, keys.SUN)
    world, albedo = _require(coll, keys.WORLD), _require(coll, keys.ALBEDO)
    tmp_scene = bpy.data.scenes.new("LAP render check")
    temp.append(tmp_scene)
    face_copy = bpy.data.objects.new("LAP check face", face.data)
    face_copy.matrix_world = face.matrix_world.copy()
    cam_copy = bpy.data.objects.new("LAP check camera", cam.data)
    cam_copy.matrix_world = turned_camera_matrix(cam.matrix_world.copy(), yaw_deg)
    sun_data = sun.data.copy()
    sun_data.use_shadow = False  # the model's shading has no cast shadows
    sun_copy = bpy.data.objects.new("LAP check sun", sun_data)
    sun_copy.matrix_world = sun.matrix_world.copy()
    temp += [face_copy, cam_copy, sun_copy, sun_data]
    for ob in (face_copy, cam_copy, sun_copy):
        tmp_scene.collection.objects.link(ob)
    albedo_raw = albedo.copy()
    temp.append(albedo_raw)
    albedo_raw.colorspace_settings.name = "Non-Color"  # the model multiplies the raw albedo values
    # the model's normals address the canonical frame, as the relief's UVs do; the head's atlas does not
    normals = None if coll.get(keys.ASSET) == "head" else coll.get(keys.NORMAL_OBJECT)
    mat = _lambertian_material(albedo_raw, normals, world_ambient(world))
    temp.append(mat)
    tmp_scene.camera = cam_copy
    tmp_scene.world = None  # the ambient term is in the material; nothing else lights the face
    if len(face.material_slots) > 1:  # the head: the atlas on the skin, its own colours on the eyes
        temp += _lambertian_slots(face_copy, face, mat, world_ambient(world))
    else:
        tmp_scene.view_layers[0].material_override = mat
    return tmp_scene


def _slot_image(material) -> bpy.types.Image | None:
    """The image a head material's colour comes from (the eye texture), or None for a plain colour."""
    node = keys.material_node_of(material, keys.NODE_EYES) if material is not None else None
    return node.image if node is not None else None


def _lambertian_slots(copy, original, skin, ambient: float) -> list:
    """Give ``copy`` (sharing ``original``'s mesh) object-level materials, leaving the mesh's own
    alone: slot 0 the Lambertian ``skin``, every other slot a Lambertian of its material's colour (the
    head's eyes, teeth and gums take no part of the atlas: their UVs are tiles of their own).  Returns
    the materials made."""
    made = []
    for index, slot in enumerate(original.material_slots):
        image = _slot_image(slot.material)
        if index == 0 or slot.material is None:
            material = skin
        elif image is not None:  # the eyes' texture, in the model's raw values like the skin's atlas
            raw = image.copy()
            raw.colorspace_settings.name = "Non-Color"
            material = _lambertian_material(raw, None, ambient)
            made += [raw, material]
        else:
            # the check's albedo is in the model's (sRGB-encoded) values, a material's colour is linear
            colour = linear_to_srgb(np.asarray(slot.material.diffuse_color[:3]))
            material = _lambertian_material(None, None, ambient, tuple(colour))
            made.append(material)
        copy.material_slots[index].link = "OBJECT"
        copy.material_slots[index].material = material
    return made


def _render_settings(tmp_scene: bpy.types.Scene, size: int, samples: int, out_path: str) -> None:
    """Cycles on the CPU with no bounces, no denoising and a fixed seed, written as a 16-bit PNG
    through the Standard view transform (whose sRGB curve :func:`srgb_to_linear` undoes)."""
    r = tmp_scene.render
    r.engine = "CYCLES"
    r.resolution_x = r.resolution_y = size
    r.resolution_percentage = 100
    r.film_transparent = False
    r.use_persistent_data = False
    r.image_settings.file_format = "PNG"
    r.image_settings.color_mode = "RGB"
    r.image_settings.color_depth = "16"
    r.filepath = out_path
    c = tmp_scene.cycles
    c.device = "CPU"
    c.samples = samples
    c.use_adaptive_sampling = False
    c.use_denoising = False
    c.max_bounces = 0  # the model has no inter-reflections
    c.filter_width = 1.0
    c.seed = 0
    vs = tmp_scene.view_settings
    vs.view_transform = "Standard"
    vs.look = "None"
    vs.exposure = 0.0
    vs.gamma = 1.0
    tmp_scene.display_settings.display_device = "sRGB"


def _read_png16(path: str) -> np.ndarray:
    import cv2

    raw = cv2.imread(path, cv2.IMREAD_UNCHANGED)
    if raw is None:
        raise RenderCheckError(f"{path}: the check render was not written; is the folder writable?")
    rgb = raw[..., :3][..., ::-1].astype(np.float64)
    return rgb / (65535.0 if raw.dtype == np.uint16 else 255.0)


def check(coll, samples: int = DEFAULT_SAMPLES, out_path: str | None = None) -> CheckResult:
    """Render ``coll`` and compare it with the model's re-rendering and the photo crop (face region)."""
    if not keys.is_reconstruction(coll):
        raise RenderCheckError(
            f"'{coll.name}' is not a LAP Face collection; select the face of a reconstruction"
        )
    t = time.perf_counter()
    rerender = scene_mod.image_to_array(_require(coll, keys.RERENDER))
    photo = scene_mod.image_to_array(_require(coll, keys.PHOTO_CROP))
    # The face region, less its outline: a pixel on the mesh's edge is part face, part background in a
    # render that integrates over the pixel, but all face for the model, which samples its centre.
    mask = erode(scene_mod.image_to_array(_require(coll, keys.MASK_VIEW))[..., 0] > 0.5, 1)
    if mask.sum() < 16:
        raise RenderCheckError(
            f"'{coll.name}': the face region is nearly empty ({int(mask.sum())} px); nothing to compare"
        )
    render, path = render_collection(coll, samples=samples, out_path=out_path)
    if render.shape != rerender.shape:
        raise RenderCheckError(f"render {render.shape} and model maps {rerender.shape} differ in size")
    s_r, p_r = image_metrics(render, rerender, mask)
    s_p, p_p = image_metrics(render, photo, mask)
    source = str(coll.get(keys.TEXTURE_SOURCE, "model"))
    keys.set_photo_check_scores(coll, s_p, p_p)
    return CheckResult(s_r, p_r, s_p, p_p, render, path, int(mask.sum()), time.perf_counter() - t,
                       texture_source=source)
