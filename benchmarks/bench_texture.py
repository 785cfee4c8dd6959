"""Speed of the photo texture (lap_model.phototexture): 1 and 6 photos at 512 px, 2 threads.

    python benchmarks/bench_texture.py [--size 512] [--repeat 5]

Times only the texture (projection, de-lighting, weights, blending, completion) on a forward pass
computed beforehand, the median of ``--repeat`` runs after a warm-up.  Targets (issue 10): <= 60 ms
for one photo, <= 150 ms for six.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
import torch

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--size", type=int, default=512)
    parser.add_argument("--repeat", type=int, default=5)
    parser.add_argument("--threads", type=int, default=2)
    args = parser.parse_args(argv)
    torch.set_num_threads(args.threads)
    from lap_model.inference.face_region import canonical_face_mask
    from lap_model.phototexture import TextureOptions, texture_fields
    from lap_model.reconstruct import _photo_tensor, _predict, load_model, prepare_photo

    model = load_model()
    names = ("samples/astronaut.png", "samples/grace_hopper.jpg")
    photos = [prepare_photo(str(ROOT / p), 128) for p in names]
    face = canonical_face_mask(128)
    for count in (1, 6):
        prepared = [photos[i % 2] for i in range(count)]
        out = _predict(model, _photo_tensor(prepared, 64, "cpu"), 0, 128)
        albedo = out.target_albedo[0].permute(1, 2, 0).numpy() / 2 + 0.5
        options = TextureOptions(size=args.size)
        texture_fields(out, prepared, 0, model.config.renderer, albedo, face, options)  # warm-up
        times = []
        for _ in range(args.repeat):
            start = time.perf_counter()
            texture_fields(out, prepared, 0, model.config.renderer, albedo, face, options)
            times.append(time.perf_counter() - start)
        print(f"texture {args.size} px, {count} photo(s), {args.threads} threads: "
              f"{1000 * np.median(times):.1f} ms (median of {args.repeat}, min {1000 * min(times):.1f})")


if __name__ == "__main__":
    main()
