"""Where the full head's front render loses SSIM against the photo crop, beside the face relief: the
SSIM map of the re-render check split into the face region's rim (within 6 px of its outline, where the
SSIM windows reach past it) and its interior, the rim by top (rows < 40 of 128), sides and bottom
(rows > 90) (research/README.md, "Where the head's front render differs").

    python research/head_front_ssim.py [--photo PATH ...] [--samples 16]
"""

from __future__ import annotations

import argparse
import os
import tempfile

os.environ.setdefault("BLENDER_USER_RESOURCES", tempfile.mkdtemp(prefix="lap_front_ssim_user_"))
PHOTOS = ("samples/astronaut.png", "samples/grace_hopper.jpg")


def regions(render, photo, face) -> dict[str, float]:
    """Mean SSIM of ``render`` against ``photo`` (H, W, 3) over the parts of the face mask ``face``."""
    import numpy as np
    import torch

    from lap_blender_addon.image_metrics import erode
    from lap_model.metrics import SSIM_WINDOW, ssim_map

    as_t = lambda a: torch.from_numpy(np.asarray(a, np.float32)).permute(2, 0, 1)[None]  # noqa: E731
    s = ssim_map(as_t(render), as_t(photo))[0].numpy()
    r = (SSIM_WINDOW - 1) // 2
    scored = erode(face, 1)
    scored[:r], scored[-r:], scored[:, :r], scored[:, -r:] = False, False, False, False
    inner = scored & erode(face, 6)
    rim, rows = scored & ~inner, np.arange(face.shape[0])[:, None] * np.ones((1, face.shape[1]))
    parts = {"all": scored, "interior": inner, "rim": rim, "rim top": rim & (rows < 40),
             "rim sides": rim & (rows >= 40) & (rows <= 90), "rim bottom": rim & (rows > 90)}  # fmt: skip
    return {name: float(s[m].mean()) for name, m in parts.items()}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--photo", action="append")
    parser.add_argument("--samples", type=int, default=16)
    args = parser.parse_args()
    import bpy

    from lap_blender_addon import api, keys, render_check
    from lap_blender_addon import scene as scene_mod

    for photo in args.photo or PHOTOS:
        for asset in ("face", "head"):
            bpy.ops.wm.read_homefile(use_empty=True)
            coll, _ = api.reconstruct_photos([photo], scene=bpy.context.scene, resolution=128, asset=asset)
            render, _ = render_check.render_collection(coll, samples=args.samples)
            crop = scene_mod.image_to_array(coll[keys.PHOTO_CROP])
            face = scene_mod.image_to_array(coll[keys.MASK_VIEW])[..., 0] > 0.5
            cells = "  ".join(f"{k} {v:.3f}" for k, v in regions(render, crop, face).items())
            print(f"{os.path.basename(photo):18s} {asset:4s}  {cells}")


if __name__ == "__main__":
    main()
