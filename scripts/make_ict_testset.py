"""Write the path-traced ICT-FaceKit test set: held-out ICT people rendered by Cycles.

    python scripts/make_ict_testset.py runs/testset            # 40 x 6 photos: runs/testset/ict_pathtraced
    python scripts/make_ict_testset.py runs/testset --raster   # by the project renderer: ict_raster

Each photo is the ICT generator's (:mod:`lap_model.data.ict`): the same held-out identity, pose,
expression, light, background, occluders and camera noise, but the head is path-traced with Cycles
in the model's camera (fov 10 deg, pixel centres) at twice the size and box-filtered: a Principled
BSDF with specular highlights whose roughness follows the gloss texture, a sun with a soft cast
shadow, a uniform sky for the ambient light (so occlusion and interreflection are real, not the
generator's estimate), four bounces.  The ground-truth depth and face mask are the exact geometry's
(the project's rasteriser, the same vertices), so only the image differs from the generator's own.
Identities come from the held-out range; nothing here is used for training or tuning.  The tuning
set of the collection fit's settings is another range of it (``--first 1000 --identities 20 --name
ict_tuning``, research/README.md).
"""

from __future__ import annotations

import argparse
import math
import os
import tempfile
from dataclasses import replace
from pathlib import Path

import numpy as np

from lap_model.config import SyntheticConfig
from lap_model.data.evalset import write_synthetic_evalset
from lap_model.data.ict import IctFaces
from lap_model.data.ict_topology import ict_topology
from lap_model.raster import box_downsample

SUPERSAMPLE = 2  # Cycles renders at twice the photo size; the photo is its 2 x 2 box average
SAMPLES = 48
ROUGHNESS_DRY, ROUGHNESS_WET = 0.55, 0.15  # gloss 0 -> 1


def _camera_to_blender(points: np.ndarray) -> np.ndarray:
    """The model's camera frame (x right, y down, z forward) -> Blender's (camera at the origin
    looking down -Z with +Y up)."""
    return np.asarray(points) * np.array([1.0, -1.0, -1.0])


def blender_fov(size: int, fov_deg: float = 10.0) -> float:
    """Cycles' horizontal field of view spans pixel edges; the model's fov spans pixel centres."""
    return 2 * math.atan(math.tan(math.radians(fov_deg / 2)) * size / (size - 1))


class CyclesHead:
    """One Cycles scene: camera, sun, sky and the ICT head mesh, its materials rebuilt per identity."""

    def __init__(self, size: int):
        import bpy

        self.bpy, self.size = bpy, size
        bpy.ops.wm.read_factory_settings(use_empty=True)
        scene = bpy.context.scene
        scene.render.engine = "CYCLES"
        scene.cycles.device = "CPU"
        scene.cycles.samples = SAMPLES
        scene.cycles.use_denoising = False
        scene.cycles.max_bounces = 4
        scene.cycles.seed = 0
        scene.render.film_transparent = True
        scene.render.resolution_x = scene.render.resolution_y = size * SUPERSAMPLE
        scene.render.resolution_percentage = 100
        scene.view_settings.view_transform = "Raw"  # values out as they are formed: albedo x light
        scene.render.image_settings.file_format = "OPEN_EXR"
        scene.render.image_settings.color_mode = "RGBA"
        cam = bpy.data.cameras.new("cam")
        cam.sensor_fit = "HORIZONTAL"
        cam.angle = blender_fov(size)
        cam.clip_start, cam.clip_end = 0.01, 10.0
        scene.camera = bpy.data.objects.new("cam", cam)
        scene.collection.objects.link(scene.camera)
        sun = bpy.data.lights.new("sun", "SUN")
        self.sun = bpy.data.objects.new("sun", sun)
        scene.collection.objects.link(self.sun)
        scene.world = bpy.data.worlds.new("sky")
        scene.world.use_nodes = True
        self.scene, self.identity, self.obj = scene, None, None
        self.out = Path(tempfile.mkdtemp(prefix="lap_ict_cycles_")) / "frame.exr"

    def _images(self, identity) -> list:
        """One Blender image per material: albedo, and its gloss as alpha (linear, not colour-managed)."""
        images = []
        for k, tex in enumerate(identity.look.textures):
            size = tex.shape[0]
            img = self.bpy.data.images.new(f"tex{k}", size, size, alpha=True, float_buffer=True)
            img.colorspace_settings.name = "Non-Color"
            img.pixels.foreach_set(np.flipud(tex).astype(np.float32).ravel())
            images.append(img)
        return images

    def _materials(self, identity) -> list:
        mats = []
        for k, img in enumerate(self._images(identity)):
            mat = self.bpy.data.materials.new(f"m{k}")
            mat.use_nodes = True
            nodes, links = mat.node_tree.nodes, mat.node_tree.links
            bsdf = nodes["Principled BSDF"]
            tex = nodes.new("ShaderNodeTexImage")
            tex.image = img
            tex.interpolation = "Linear"
            rough = nodes.new("ShaderNodeMapRange")
            rough.inputs["To Min"].default_value = ROUGHNESS_DRY
            rough.inputs["To Max"].default_value = ROUGHNESS_WET
            links.new(tex.outputs["Color"], bsdf.inputs["Base Color"])
            links.new(tex.outputs["Alpha"], rough.inputs["Value"])
            links.new(rough.outputs["Result"], bsdf.inputs["Roughness"])
            mats.append(mat)
        return mats

    def _build_mesh(self, identity, vertices_cam: np.ndarray):
        bpy = self.bpy
        if self.obj is not None:
            bpy.data.objects.remove(self.obj)
        topo = ict_topology()
        mesh = bpy.data.meshes.new("head")
        mesh.from_pydata(_camera_to_blender(vertices_cam).tolist(), [], topo.geometry_triangles.tolist())
        uv = topo.uv[topo.triangles].reshape(-1, 2) * np.array([1.0, -1.0]) + np.array([0.0, 1.0])
        layer = mesh.uv_layers.new(name="UVMap")
        layer.data.foreach_set("uv", uv.astype(np.float32).ravel())
        for mat in self._materials(identity):
            mesh.materials.append(mat)
        mesh.polygons.foreach_set("material_index", topo.material.astype(np.int32))
        mesh.polygons.foreach_set("use_smooth", np.ones(len(topo.triangles), bool))
        mesh.update()
        self.obj = bpy.data.objects.new("head", mesh)
        self.scene.collection.objects.link(self.obj)
        self.identity = identity.index

    def render(self, identity, vertices_cam: np.ndarray, light) -> np.ndarray:
        """(2S, 2S, 4) linear RGBA of the head alone (straight alpha)."""
        if self.identity != identity.index:
            self._build_mesh(identity, vertices_cam)
        else:
            co = _camera_to_blender(vertices_cam).astype(np.float32).ravel()
            self.obj.data.vertices.foreach_set("co", co)
            self.obj.data.update()
        self._light(light)
        self.scene.render.filepath = str(self.out)
        self.bpy.ops.render.render(write_still=True)
        return _read_exr(self.out)

    def _light(self, light) -> None:
        from mathutils import Vector

        colour = tuple(float(c) for c in light.colour)
        self.sun.data.color = colour
        # A Lambertian albedo a under a sun of strength E reflects a E cos / pi: E = pi x diffuse.
        self.sun.data.energy = float(math.pi * light.diffuse)
        self.sun.data.angle = math.radians(2.0 + 6.0 * light.shadow_softness)
        toward = Vector(_camera_to_blender(light.direction[None])[0])
        self.sun.rotation_euler = (-toward).to_track_quat("-Z", "Y").to_euler()
        bg = self.scene.world.node_tree.nodes["Background"]
        bg.inputs["Color"].default_value = (*[light.ambient * c for c in colour], 1.0)
        bg.inputs["Strength"].default_value = 1.0


def _read_exr(path: Path) -> np.ndarray:
    import bpy

    img = bpy.data.images.load(str(path), check_existing=False)
    w, h = img.size
    pixels = np.empty(w * h * 4, np.float32)
    img.pixels.foreach_get(pixels)
    bpy.data.images.remove(img)
    return np.flipud(pixels.reshape(h, w, 4))


class PathTracedIctFaces(IctFaces):
    """The ICT generator with each lit head path-traced by Cycles; ground truth from the rasteriser."""

    def __init__(self, cfg: SyntheticConfig, seed: int = 0):
        super().__init__(cfg, seed)
        self.cycles = CyclesHead(cfg.image_size)

    def render(self, identity, vertices_cam, light, backdrop):
        raster = super().render(identity, vertices_cam, light, backdrop)
        if light is None:  # the canonical (unlit) views stay the generator's
            return raster
        rgba = self.cycles.render(identity, vertices_cam, light)
        alpha = box_downsample(rgba[..., 3].astype(np.float64), SUPERSAMPLE)
        premultiplied = box_downsample((rgba[..., :3] * rgba[..., 3:]).astype(np.float64), SUPERSAMPLE)
        colour = premultiplied + (1 - alpha[..., None]) * backdrop
        return replace(raster, colour=colour.astype(np.float32), coverage=alpha.astype(np.float32))


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("root")
    p.add_argument("--identities", type=int, default=40)
    p.add_argument("--photos", type=int, default=6)
    p.add_argument("--difficulty", type=float, default=0.6)
    p.add_argument("--first", type=int, default=0, help="the first held-out identity (another set)")
    p.add_argument("--raster", action="store_true", help="the project's renderer instead of Cycles")
    p.add_argument("--name", default=None, help="the set's folder (default ict_pathtraced or ict_raster)")
    args = p.parse_args(argv)
    os.environ.setdefault("BLENDER_USER_RESOURCES", tempfile.mkdtemp(prefix="lap_ict_user_"))
    cfg = SyntheticConfig(image_size=64)
    faces = IctFaces(cfg, seed=0) if args.raster else PathTracedIctFaces(cfg, seed=0)
    name = args.name or ("ict_raster" if args.raster else "ict_pathtraced")
    out = write_synthetic_evalset(args.root, name, faces, identities=args.identities,
                                  photos_per_identity=args.photos, difficulty=args.difficulty,
                                  first=args.first)  # fmt: skip
    print(out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
