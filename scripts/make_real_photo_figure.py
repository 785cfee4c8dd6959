"""What the shipped model does on real photos: the landmark prior's mesh beside the final one.

    python scripts/make_real_photo_figure.py [--weights FILE] [--out docs/img/real_photos.png]

Columns: the face crop the model saw, the model's re-rendering of it, the albedo (the photo texture),
the MediaPipe landmark prior's depth shaded frontally and from 45 degrees to the side, the model's
final (personalised) depth shaded the same two ways, and the final depth in the photo's own view
(near = bright).  The photos are the public-domain
samples in samples/ (see samples/SOURCES.md).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
import torch
from PIL import Image, ImageDraw

from lap_model.reconstruct import load_model, reconstruct
from lap_model.renderer import depth_to_normals, warp_canonical

ROOT = Path(__file__).resolve().parents[1]


def shaded(depth: np.ndarray, fov: float, yaw_deg: float = 0.0, rcfg=None) -> np.ndarray:
    """Grey Lambertian render of a depth map lit from the camera, optionally turned by ``yaw_deg``."""
    d = torch.from_numpy(depth)[None].float()
    n = depth_to_normals(d, fov)[0]
    grey = (-n[..., 2]).clamp(0, 1) * 0.85 + 0.1
    img = grey[None, None].repeat(1, 3, 1, 1) * 2 - 1
    if yaw_deg:
        view = torch.zeros(1, 6)
        view[0, 1] = yaw_deg / rcfg.xyz_rotation_range_deg
        img, mask, _ = warp_canonical(img, d, view, rcfg)
        img = torch.where(mask[:, None], img, torch.ones_like(img))
    return ((img[0].permute(1, 2, 0).numpy() + 1) / 2).clip(0, 1)


def depth_image(depth_view: np.ndarray) -> np.ndarray:
    finite = np.isfinite(depth_view)
    out = np.ones(depth_view.shape + (3,), np.float32)
    if finite.any():
        lo, hi = np.nanpercentile(depth_view, 1), np.nanpercentile(depth_view, 99)
        v = 1 - (depth_view - lo) / max(hi - lo, 1e-6)
        out[finite] = np.clip(v[finite], 0, 1)[:, None] * 0.9 + 0.05
    return out


def _prior_at(rec, size: int) -> np.ndarray:
    """The aggregated landmark prior depth at the reconstruction's resolution (bilinear)."""
    prior = torch.from_numpy(rec.prior_depth)[None, None]
    return torch.nn.functional.interpolate(prior, size=(size, size), mode="bilinear")[0, 0].numpy()


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--weights", default=None)
    p.add_argument("--out", default=str(ROOT / "docs" / "img" / "real_photos.png"))
    p.add_argument("--resolution", type=int, default=128)
    args = p.parse_args()
    loaded = load_model(args.weights)
    rcfg = loaded.config.renderer
    photos = [ROOT / "samples" / "astronaut.png", ROOT / "samples" / "grace_hopper.jpg"]
    titles = ["photo crop", "re-rendering", "texture", "prior (front)", "prior (45°)", "final (front)",
              "final (45°)", "final in view"]  # fmt: skip
    rows = []
    for photo in photos:
        rec = reconstruct([photo], resolution=args.resolution, model=loaded)
        prior = _prior_at(rec, args.resolution)
        texture = np.asarray(Image.fromarray((rec.texture * 255).astype(np.uint8)).resize(
            (args.resolution, args.resolution), Image.LANCZOS), np.float32) / 255  # fmt: skip
        cols = [
            rec.image,
            rec.rerender,
            texture,
            shaded(prior, rec.fov_deg),
            shaded(prior, rec.fov_deg, 45.0, rcfg),
            shaded(rec.depth, rec.fov_deg),
            shaded(rec.depth, rec.fov_deg, 45.0, rcfg),
            depth_image(rec.depth_view),
        ]
        rows.append(np.concatenate(cols, axis=1))
    grid = (np.concatenate(rows, axis=0) * 255).round().astype(np.uint8)
    header = 16
    canvas = Image.new("RGB", (grid.shape[1], grid.shape[0] + header), "white")
    canvas.paste(Image.fromarray(grid), (0, header))
    draw = ImageDraw.Draw(canvas)
    for i, t in enumerate(titles):
        draw.text((i * args.resolution + 4, 2), t, fill=(0, 0, 0))
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    canvas.save(args.out)
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
