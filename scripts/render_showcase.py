#!/usr/bin/env python3
"""Render the README / docs showcase: photo -> LAP Face in Blender.

    python scripts/render_showcase.py [--photo PATH] [--weights FILE] [--out docs/img/showcase.png]
        [--size 256] [--samples 32] [--overwrite]

One row per photo (default: scikit-image's astronaut, NASA, public domain): the face crop the model saw,
the model's own re-rendering, the Blender scene rendered by Cycles from the placed camera (the artist's
material, sun and world), the re-render check's Lambertian render, and the mesh from a three-quarter
view in clay.  Uses the shipped weights unless --weights is given; run it once a trained model ships.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import tempfile
from pathlib import Path

os.environ.setdefault("BLENDER_USER_RESOURCES", tempfile.mkdtemp(prefix="lap_showcase_user_"))
ROOT = Path(__file__).resolve().parents[1]


def _render(scene, camera, size: int, samples: int, path: str):
    import bpy
    import cv2
    import numpy as np

    r = scene.render
    scene.camera = camera
    r.engine = "CYCLES"
    r.resolution_x = r.resolution_y = size
    r.resolution_percentage = 100
    r.image_settings.file_format = "PNG"
    r.image_settings.color_mode = "RGB"
    r.filepath = path
    scene.cycles.device = "CPU"
    scene.cycles.samples = samples
    scene.cycles.use_denoising = False
    scene.view_settings.view_transform = "Standard"
    bpy.ops.render.render(write_still=True)
    return cv2.imread(path)[..., ::-1].astype(np.float32) / 255.0


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--photo", action="append", help="a photo (repeatable; default: the astronaut)")
    p.add_argument("--weights", help="weights file (default: the shipped model)")
    p.add_argument("--out", default=str(ROOT / "docs" / "img" / "showcase.png"))
    p.add_argument("--size", type=int, default=256)
    p.add_argument("--samples", type=int, default=32)
    p.add_argument("--overwrite", action="store_true")
    args = p.parse_args(argv)
    out = Path(args.out)
    if out.exists() and not args.overwrite:
        print(f"error: {out} exists; pass --overwrite to replace it", file=sys.stderr)
        return 2

    import bpy
    import cv2
    import numpy as np
    from mathutils import Matrix, Vector

    from lap_blender_addon import api, render_check

    tmp = Path(tempfile.mkdtemp(prefix="lap_showcase_"))
    photos = args.photo
    if not photos:
        from skimage import data

        photos = [str(tmp / "astronaut.png")]
        cv2.imwrite(photos[0], data.astronaut()[..., ::-1].copy())
    s = args.size
    rows = []
    for i, photo in enumerate(photos):
        bpy.ops.wm.read_homefile(use_empty=True)
        scene = bpy.context.scene
        coll, computed = api.reconstruct_photos(
            [photo], scene=scene, resolution=128, weights_path=args.weights
        )
        rec = computed.reconstruction

        def up(img):
            return cv2.resize(np.asarray(img, np.float32), (s, s), interpolation=cv2.INTER_CUBIC)

        check, _ = render_check.render_collection(
            coll, samples=args.samples, out_path=str(tmp / f"check{i}.png")
        )
        shaded = _render(scene, coll["lap_camera"], s, args.samples, str(tmp / f"scene{i}.png"))
        # a three-quarter clay view: the camera turned 35 degrees about the face's vertical axis
        clay = bpy.data.materials.new("clay")
        clay.diffuse_color = (0.8, 0.8, 0.8, 1)
        if clay.node_tree is None:
            clay.use_nodes = True
        bsdf = next(n for n in clay.node_tree.nodes if n.type == "BSDF_PRINCIPLED")
        bsdf.inputs["Base Color"].default_value = (0.22, 0.22, 0.22, 1)  # dark clay: the scene sun and world are bright  # noqa: E501
        bpy.context.view_layer.material_override = clay
        cam = coll["lap_camera"]
        turned = bpy.data.objects.new("three quarter", cam.data)
        scene.collection.objects.link(turned)
        turned.matrix_world = Matrix.Rotation(math.radians(35), 4, "Z") @ cam.matrix_world
        key = bpy.data.objects.new("key", bpy.data.lights.new("key", "SUN"))
        key.data.energy = 0.8  # with the scene sun and world already lighting it; more blows the clay out
        key.rotation_euler = (Vector((-0.5, 0.8, -0.3))).to_track_quat("-Z", "Y").to_euler()
        scene.collection.objects.link(key)
        three_quarter = _render(scene, turned, s, args.samples, str(tmp / f"clay{i}.png"))
        rows.append(
            np.concatenate(
                [up(rec.image), up(rec.rerender), shaded, up(np.clip(check, 0, 1)), three_quarter], axis=1
            )
        )
    sheet = np.concatenate(rows, axis=0)
    out.parent.mkdir(parents=True, exist_ok=True)
    cv2.imwrite(str(out), (np.clip(sheet, 0, 1)[..., ::-1] * 255).round().astype(np.uint8))
    print(
        f"wrote {out}: photo crop | model re-rendering | Blender (Cycles) | check render | three-quarter clay"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
