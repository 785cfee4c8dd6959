"""Speed of the photo texture (lap_model.phototexture): 1 and 6 photos at 512 px, 2 threads.

    python benchmarks/bench_texture.py [--size 512] [--repeat 15]

Times only the texture (projection, de-lighting, weights, blending, completion) on a forward pass
computed beforehand, the median and the minimum of ``--repeat`` runs after a warm-up.  Six distinct
photo objects (copies), so nothing is shared between them.  Side by side, the baseline: the network's
albedo upsampled to the same size (``texture="model"``, what the asset had before the photo texture),
the photo texture without 0.8's denoising of each photo (``TextureOptions.denoise`` 0), the photo texture
with 0.2's geometry grid (twice the crop's resolution, ``GEOMETRY_FACTOR`` 2), and
the previous photo texture's z-buffer (the differentiable span rasteriser of the training renderer on
a 64 x 64 grid of the surface), per photo.  Targets (issue 10): <= 60 ms for one photo,
<= 150 ms for six.  The machine's load average is printed: on a shared machine, read the minimum.
"""

from __future__ import annotations

import argparse
import copy
import os
import time
from pathlib import Path

import numpy as np
import torch

ROOT = Path(__file__).resolve().parents[1]


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--size", type=int, default=512)
    parser.add_argument("--repeat", type=int, default=15)
    parser.add_argument("--threads", type=int, default=2)
    args = parser.parse_args(argv)
    torch.set_num_threads(args.threads)
    import cv2

    cv2.setNumThreads(args.threads)
    from lap_model import phototexture
    from lap_model.inference.conversion import photo_views
    from lap_model.inference.face_region import canonical_face_mask
    from lap_model.phototexture import TextureOptions, texture_fields
    from lap_model.reconstruct import load_model, predict, prepare, prepare_photo

    model = load_model()
    names = ("samples/astronaut.png", "samples/grace_hopper.jpg")
    photos = [prepare_photo(str(ROOT / p), 128) for p in names]
    face = canonical_face_mask(128)
    print(f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")
    default_geometry = phototexture.GEOMETRY_FACTOR
    for count in (1, 6):
        prepared = [copy.deepcopy(photos[i % 2]) for i in range(count)]
        out = predict(model, prepare(prepared, model).tensor, 0, 128)
        albedo = out.target_albedo[0].permute(1, 2, 0).numpy() / 2 + 0.5
        seen_as = photo_views(out, model.config)
        for source, geometry, denoise in (("photos", 1, True), ("photos", 1, False), ("photos", 2, True),
                                          ("model", 1, True)):  # fmt: skip
            phototexture.GEOMETRY_FACTOR = geometry  # 2: the finer geometry grid of 0.2 (the baseline)
            options = TextureOptions(source=source, size=args.size, denoise=None if denoise else 0.0)
            args_ = (out, prepared, 0, model.config.renderer, albedo, face, options, *seen_as)
            times = timed(lambda a=args_: texture_fields(*a), args.repeat)
            label = "" if source == "model" else (" denoised" if denoise else " not denoised")
            print(f"texture={source!r:9} geometry x{geometry}{label:13} {args.size} px, {count} photo(s), "
                  f"{args.threads} threads: {1000 * np.median(times):6.1f} ms median, "
                  f"{1000 * min(times):6.1f} ms min (of {args.repeat})")
        phototexture.GEOMETRY_FACTOR = default_geometry
    old_zbuffer(model, out.target_depth[0].numpy(), args.size, args.repeat)


def timed(run, repeat: int) -> list[float]:
    run()  # warm-up
    times = []
    for _ in range(repeat):
        start = time.perf_counter()
        run()
        times.append(time.perf_counter() - start)
    return times


def old_zbuffer(model, depth: np.ndarray, size: int, repeat: int) -> None:
    """The z-buffer per photo of the predicted ``depth``: now (splatted,
    lap_model.phototexture.project.zbuffer) and before (the span rasteriser)."""
    from lap_model.inference.face_region import canonical_face_mask
    from lap_model.phototexture import make_surface
    from lap_model.phototexture.project import project, to_view, zbuffer
    from lap_model.renderer import rasterize_depth
    from lap_model.surface import surface_depth, texel_points, upsample

    cfg = model.config.renderer
    face = canonical_face_mask(128)
    surface = make_surface(depth, face, size, cfg.fov_deg)
    rot, trans = np.eye(3), np.zeros(3)
    view = to_view(surface.splat_points.reshape(-1, 3), rot, trans, cfg.rot_center_depth)
    now = timed(lambda: zbuffer(*project(view, 128, cfg.fov_deg), 128), repeat)
    coarse = texel_points(upsample(surface_depth(depth, face), 64), 128, cfg.fov_deg).astype(np.float32)
    coarse = torch.from_numpy(to_view(coarse, rot, trans, cfg.rot_center_depth)[None])
    with torch.no_grad():
        before = timed(lambda: rasterize_depth(coarse, cfg.fov_deg, 128), repeat)
    print(f"z-buffer per photo: splatted {1000 * min(now):.1f} ms min, "
          f"previous (span rasteriser, 64 x 64 grid) {1000 * min(before):.1f} ms min")


if __name__ == "__main__":
    main()
