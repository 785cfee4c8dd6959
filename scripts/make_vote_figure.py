#!/usr/bin/env python3
"""The consensus vote's figure (docs/img/texture_vote.png): held-out synthetic collections whose target
photo has an occluder, and the texture made from their six photos with and without the vote.

    python scripts/make_vote_figure.py [--out docs/img/texture_vote.png] [--collections 11 13] [--overwrite]

Rows: held-out collections (``SyntheticFaces.heldout_index(k)``, difficulty 0.6, seed k), the
target being the photo whose face the generator's occluders cover most.  Columns: the six photos
(the target framed in red); the texture without the vote (``blend.CONSENSUS_MIN_PHOTOS`` set past the
set size: a weighted mean); with it (the default); the generator's true albedo.  Textures are shown
in the canonical frame, inside the face oval, with the per-channel gain that best matches the truth
(as ``lap_model.texture_check`` scores them), and that PSNR in the title.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def most_occluded(coll) -> int:
    covered = [(coll.occluded[i] & coll.mask[i]).sum() / max(int(coll.mask[i].sum()), 1)
               for i in range(len(coll))]
    return int(np.argmax(covered))


def textures(coll, target: int, model) -> tuple[np.ndarray, np.ndarray]:
    """(without the vote, with it), each (S, S, 3) at the collection's size, gain-matched to the truth."""
    import cv2

    from lap_model.phototexture import blend
    from lap_model.reconstruct import reconstruct

    photos = [np.ascontiguousarray(im) for im in coll.images]
    out = []
    saved = blend.CONSENSUS_MIN_PHOTOS
    for threshold in (len(photos) + 1, saved):
        blend.CONSENSUS_MIN_PHOTOS = threshold
        try:
            rec = reconstruct(photos, target=target, resolution=128, detect=False, model=model)
        finally:
            blend.CONSENSUS_MIN_PHOTOS = saved
        size = coll.canonical_albedo.shape[0]
        out.append(cv2.resize(rec.texture, (size, size), interpolation=cv2.INTER_AREA))
    return out[0], out[1]


def gain_matched(texture: np.ndarray, truth: np.ndarray, mask: np.ndarray) -> tuple[np.ndarray, float]:
    """(the texture times its best per-channel gain, inside ``mask``; its PSNR), as lap_model.texture_check
    scores it."""
    from lap_model.texture_check import best_gain, gain_psnr

    gain = best_gain(texture, truth, mask)
    return np.clip(texture * gain, 0, 1) * mask[..., None], gain_psnr(texture, truth, mask)


def draw(rows: list, out: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(len(rows), 9, figsize=(18, 2.3 * len(rows)), squeeze=False)
    for ax_row, (k, coll, target, panels) in zip(axes, rows, strict=True):
        for i, ax in enumerate(ax_row[:6]):
            ax.imshow(np.clip(coll.images[i], 0, 1))
            ax.set_title(f"collection {k}, photo {i}" + (" (target)" if i == target else ""), fontsize=8)
            if i == target:
                for side in ax.spines.values():
                    side.set_edgecolor("red")
                    side.set_linewidth(3)
        for ax, (title, image) in zip(ax_row[6:], panels, strict=True):
            ax.imshow(image)
            ax.set_title(title, fontsize=8)
        for ax in ax_row:
            ax.set_xticks([])
            ax.set_yticks([])
    fig.tight_layout()
    fig.savefig(out, dpi=100)
    plt.close(fig)


def main(argv=None) -> int:
    from lap_model.data.synthetic import SyntheticFaces
    from lap_model.reconstruct import load_model

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=ROOT / "docs" / "img" / "texture_vote.png")
    parser.add_argument("--collections", type=int, nargs="+", default=[11, 13])
    parser.add_argument("--overwrite", action="store_true")
    args = parser.parse_args(argv)
    if args.out.exists() and not args.overwrite:
        print(f"{args.out} exists; pass --overwrite to replace it", file=sys.stderr)
        return 2
    model = load_model()
    faces = SyntheticFaces()
    rows = []
    for k in args.collections:
        coll = faces.render_collection(faces.heldout_index(k), 6, 0.6, rng_or_seed=k)
        target = most_occluded(coll)
        plain, voted = textures(coll, target, model)
        truth, mask = coll.canonical_albedo, coll.canonical_mask
        (plain, p_psnr), (voted, v_psnr) = (gain_matched(t, truth, mask) for t in (plain, voted))
        panels = [(f"without the vote, {p_psnr:.1f} dB", plain), (f"with the vote, {v_psnr:.1f} dB", voted),
                  ("true albedo", np.clip(truth, 0, 1) * mask[..., None])]
        rows.append((k, coll, target, panels))
        print(f"collection {k}: target photo {target}; texture PSNR without / with the vote "
              f"{p_psnr:.2f} / {v_psnr:.2f} dB")
    draw(rows, args.out)
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
