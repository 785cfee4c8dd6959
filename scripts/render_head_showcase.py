#!/usr/bin/env python3
"""Render the full-head showcase: the photo crop beside the head orbited 0 / 45 / 90 degrees.

    python scripts/render_head_showcase.py [--photo PATH] [--out docs/img/head_showcase.png]
        [--size 256] [--samples 16] [--expression PHOTO|NEUTRAL] [--overwrite]

One row per photo (default: scikit-image's astronaut, NASA, public domain): the face crop the model
saw, then Cycles renders of the full head (``asset="head"``) from the model's camera turned about the
head's vertical axis, lit by the reconstruction's own sun and world.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import tempfile
from pathlib import Path

os.environ.setdefault("BLENDER_USER_RESOURCES", tempfile.mkdtemp(prefix="lap_head_showcase_user_"))
ROOT = Path(__file__).resolve().parents[1]

ANGLES = (0, 45, 90)


def orbit_renders(scene, coll, size: int, samples: int, tmp: Path) -> list:
    """Cycles renders from the reconstruction's camera turned by each of :data:`ANGLES` about the head."""
    import bpy
    from mathutils import Matrix, Vector
    from render_showcase import _render

    from lap_blender_addon import keys

    cam, head = coll[keys.CAMERA], coll[keys.HEAD_OBJECT]
    corners = [head.matrix_world @ Vector(c) for c in head.bound_box]
    centre = sum(corners, Vector()) / 8
    out = []
    for angle in ANGLES:
        turned = bpy.data.objects.new(f"orbit {angle}", cam.data)
        scene.collection.objects.link(turned)
        about = Matrix.Translation(centre) @ Matrix.Rotation(math.radians(angle), 4, "Z")
        turned.matrix_world = about @ Matrix.Translation(-centre) @ cam.matrix_world
        out.append(_render(scene, turned, size, samples, str(tmp / f"orbit{angle}.png")))
    return out


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--photo", action="append", help="a photo (repeatable; default: the astronaut)")
    p.add_argument("--weights", help="weights file (default: the shipped model)")
    p.add_argument("--out", default=str(ROOT / "docs" / "img" / "head_showcase.png"))
    p.add_argument("--size", type=int, default=256)
    p.add_argument("--samples", type=int, default=16)
    p.add_argument("--expression", default="PHOTO", choices=("PHOTO", "NEUTRAL"))
    p.add_argument("--overwrite", action="store_true")
    args = p.parse_args(argv)
    out = Path(args.out)
    if out.exists() and not args.overwrite:
        print(f"error: {out} exists; pass --overwrite to replace it", file=sys.stderr)
        return 2
    import bpy
    import cv2
    import numpy as np

    from lap_blender_addon import api

    tmp = Path(tempfile.mkdtemp(prefix="lap_head_showcase_"))
    photos = args.photo
    if not photos:
        from skimage import data

        photos = [str(tmp / "astronaut.png")]
        cv2.imwrite(photos[0], data.astronaut()[..., ::-1].copy())
    rows = []
    for photo in photos:
        bpy.ops.wm.read_homefile(use_empty=True)
        scene = bpy.context.scene
        coll, computed = api.reconstruct_photos(
            [photo], scene=scene, resolution=128, weights_path=args.weights, asset="head",
            head_expression=args.expression,
        )  # fmt: skip
        crop = cv2.resize(computed.reconstruction.image, (args.size, args.size), interpolation=cv2.INTER_AREA)
        rows.append(np.concatenate([crop, *orbit_renders(scene, coll, args.size, args.samples, tmp)], 1))
    out.parent.mkdir(parents=True, exist_ok=True)
    sheet = np.concatenate(rows, 0)
    cv2.imwrite(str(out), (np.clip(sheet, 0, 1)[..., ::-1] * 255).round().astype(np.uint8))
    print(f"wrote {out}: photo crop | head at {' / '.join(str(a) for a in ANGLES)} deg (Cycles)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
