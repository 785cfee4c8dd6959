#!/usr/bin/env python3
"""The photo texture's showcase (docs/img/showcase_texture.png): each real sample photo beside Cycles
renders of the scene the add-on builds from it, from the placed camera and from a three-quarter view.

    python scripts/render_texture_showcase.py [--out docs/img/showcase_texture.png] [--size 320]
        [--samples 32] [--yaw 35] [--overwrite]

Rows: samples/astronaut.png and samples/grace_hopper.jpg (public domain, samples/SOURCES.md).  Columns:
the photo, cropped the way the model saw it (from the original at the render's size); Cycles from the
placed camera; Cycles with the camera turned ``--yaw`` deg about the face.  The renders use the
re-render check's set-up (the photo texture as a Lambertian material under the predicted sun and
ambient, lap_blender_addon.render_check), the same renders scripts/measure_texture.py scores.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
from pathlib import Path

os.environ.setdefault("BLENDER_USER_RESOURCES", tempfile.mkdtemp(prefix="lap_showcase_user_"))
ROOT = Path(__file__).resolve().parents[1]

PHOTOS = ("samples/astronaut.png", "samples/grace_hopper.jpg")


def photo_crop(path: str, resolution: int, size: int):
    """The model's crop of the photo, resampled from the original at ``size`` pixels."""
    import cv2
    import numpy as np

    from lap_model.reconstruct import prepare_photo

    prepared = prepare_photo(path, resolution)
    m = np.asarray(prepared.info.crop_to_original, dtype=np.float64)
    scale = resolution / size  # output pixel -> crop pixel (pixel areas aligned)
    a = m[:2, :2] * scale
    b = m[:2, :2] @ np.full(2, 0.5 * scale - 0.5) + m[:2, 2]
    return cv2.warpAffine(prepared.image, np.hstack([a, b[:, None]]), (size, size),
                          flags=cv2.WARP_INVERSE_MAP | cv2.INTER_AREA, borderMode=cv2.BORDER_REPLICATE)


def label(image, text: str):
    import cv2

    out = image.copy()
    cv2.putText(out, text, (8, 22), cv2.FONT_HERSHEY_SIMPLEX, 0.6, (0, 0, 0), 3, cv2.LINE_AA)
    cv2.putText(out, text, (8, 22), cv2.FONT_HERSHEY_SIMPLEX, 0.6, (1, 1, 1), 1, cv2.LINE_AA)
    return out


def row(path: str, size: int, samples: int, yaw: float):
    import bpy
    import numpy as np

    from lap_blender_addon import api, render_check

    bpy.ops.wm.read_homefile(use_empty=True)
    coll, _ = api.reconstruct_photos([path], scene=bpy.context.scene, resolution=128)
    panels = [label(photo_crop(path, 128, size), "photo")]
    for angle, name in ((0.0, "Cycles, placed camera"), (yaw, f"Cycles, {yaw:g} deg")):
        render, _ = render_check.render_collection(coll, samples=samples, size=size, yaw_deg=angle)
        # In the model's value space, which is the photo's own (the check undoes the view transform).
        panels.append(label(np.clip(render, 0, 1).astype(np.float32), name))
    return np.concatenate(panels, axis=1)


def main(argv=None) -> int:
    import cv2
    import numpy as np

    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--out", default=str(ROOT / "docs" / "img" / "showcase_texture.png"))
    p.add_argument("--size", type=int, default=320)
    p.add_argument("--samples", type=int, default=32)
    p.add_argument("--yaw", type=float, default=35.0)
    p.add_argument("--overwrite", action="store_true")
    args = p.parse_args(argv)
    out = Path(args.out)
    if out.exists() and not args.overwrite:
        print(f"error: {out} exists; pass --overwrite to replace it", file=sys.stderr)
        return 2
    rows = [row(str(ROOT / photo), args.size, args.samples, args.yaw) for photo in PHOTOS]
    sheet = np.concatenate(rows, axis=0)
    out.parent.mkdir(parents=True, exist_ok=True)
    cv2.imwrite(str(out), np.round(np.clip(sheet, 0, 1) * 255).astype(np.uint8)[..., ::-1],
                [cv2.IMWRITE_PNG_COMPRESSION, 9])
    print(f"wrote {out} ({sheet.shape[1]} x {sheet.shape[0]})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
