"""The tuning table of 0.8's photo texture (docs/texture.md, "0.8"): the blend's detail power and the
photos' denoise strength, scored on held-out synthetic collections with the two numbers of
lap_model.texture_check (texture PSNR against the true albedo, the left-out photo's SSIM from its
predicted view).

    python research/tune_texture.py [--first 10] [--count 10] [--settings 8:0 2:2 ...]

Each setting is POWER:STRENGTH (``blend.DETAIL_POWER``, ``reconstruct(texture_denoise=)``).  The
defaults are the table's cells; collections 10-19 are the tuning set (0-9 and 20-39 are reported).
One reconstruction per collection and setting (the collection fit included): about 5 s each here.
"""

from __future__ import annotations

import argparse
import os

import numpy as np

TABLE = ("8:0", "8:1", "8:2", "4:0", "4:2", "2:0", "2:1", "2:2", "2:3", "1:0", "1:1", "1:2", "1:3")


def score(model, coll, power: int, strength: float) -> tuple[float, float]:
    """(texture PSNR, left-out SSIM) of one collection with the detail power and denoise strength."""
    import cv2

    from lap_model import texture_check as mt
    from lap_model.phototexture import blend
    from lap_model.reconstruct import reconstruct

    photos = [np.ascontiguousarray(img) for img in coll.images]
    default_power, blend.DETAIL_POWER = blend.DETAIL_POWER, power
    try:
        rec = reconstruct(photos, target=1, resolution=128, detect=False, model=model, texture_exclude=(0,),
                          texture_denoise=strength)  # fmt: skip
    finally:
        blend.DETAIL_POWER = default_power
    size = coll.canonical_albedo.shape[0]
    texture = cv2.resize(rec.texture, (size, size), interpolation=cv2.INTER_AREA)
    psnr = mt.gain_psnr(texture, coll.canonical_albedo, coll.canonical_mask)
    truth = np.clip(cv2.resize(coll.images[0], (128, 128), interpolation=cv2.INTER_CUBIC), 0, 1)
    image, covered = mt.render_from(rec, rec.views[0], rec.lights[0])
    return psnr, mt.masked_ssim(image, truth, mt.mask_at(coll.mask[0], 128) & covered)


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--first", type=int, default=10)
    parser.add_argument("--count", type=int, default=10)
    parser.add_argument("--settings", nargs="+", default=list(TABLE), metavar="POWER:STRENGTH")
    args = parser.parse_args(argv)
    import torch

    torch.set_num_threads(int(os.environ.get("OMP_NUM_THREADS", "2")))
    from lap_model.data.synthetic import SyntheticFaces
    from lap_model.reconstruct import load_model

    model, faces = load_model(), SyntheticFaces()
    settings = [(int(p), float(s)) for p, s in (item.split(":") for item in args.settings)]
    scores = {setting: [] for setting in settings}
    for k in range(args.first, args.first + args.count):
        coll = faces.render_collection(faces.heldout_index(k), 6, 0.6, rng_or_seed=k)
        for setting in settings:
            scores[setting].append(score(model, coll, *setting))
    print(f"held-out collections {args.first}-{args.first + args.count - 1}, photo 0 left out:")
    for (power, strength), values in scores.items():
        psnr, ssim = np.mean(values, axis=0)
        print(f"  detail power {power}, denoise {strength:g}: texture PSNR {psnr:.2f} dB, SSIM {ssim:.3f}")


if __name__ == "__main__":
    main()
