"""Speed of the collection fit (lap_model.inference.collection_fit): 3, 4 and 6 photos, 2 threads;
and of registering a left-out photo to the finished asset (``register_photo``).

    python benchmarks/bench_collection_fit.py [--repeat 3] [--steps 150]

Times ``reconstruct`` at 128 px with the 512 px photo texture, on held-out synthetic collections
(``detect=False``: the crops are given), with the collection fit and, side by side in the same run,
without it (the baseline: the networks alone), the median and the minimum of ``--repeat`` runs after a
warm-up.  The fit's own seconds are the difference.  The machine's load average is printed: on a
shared machine, read the minimum.  Last, ``register_photo`` of photo 0 (left out of the texture) to
the six-photo asset at 128 px, with its default steps.
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path

import numpy as np
import torch
from bench_texture import timed  # this folder is sys.path[0] when a benchmark runs

ROOT = Path(__file__).resolve().parents[1]


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--steps", type=int, default=None, help="fit steps (default: the package's)")
    parser.add_argument("--threads", type=int, default=2)
    args = parser.parse_args(argv)
    torch.set_num_threads(args.threads)
    from lap_model.config import CollectionFitConfig
    from lap_model.data.synthetic import SyntheticFaces
    from lap_model.reconstruct import load_model, reconstruct

    model = load_model()
    fit = CollectionFitConfig() if args.steps is None else CollectionFitConfig(steps=args.steps)
    faces = SyntheticFaces()
    coll = faces.render_collection(faces.heldout_index(40), 6, 0.6, rng_or_seed=40)
    photos = [np.ascontiguousarray(im) for im in coll.images]
    print(f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores; fit: {fit.steps} steps")
    for count in (3, 4, 6):
        row = []
        for setting in (False, fit):
            times = timed(lambda s=setting, c=count: reconstruct(photos[:c], resolution=128, detect=False,
                                                                 model=model, collection_fit=s), args.repeat)
            row.append(times)
            label = "with the collection fit" if setting else "networks alone (baseline)"
            print(f"{count} photos, {label:27s}: median {1e3 * np.median(times):7.0f} ms, "
                  f"min {1e3 * min(times):7.0f} ms")
        extra = 1e3 * (np.median(row[1]) - np.median(row[0]))
        print(f"{count} photos, the fit itself (the difference): median {extra:7.0f} ms")
    register_left_out(model, photos, args.repeat)


def register_left_out(model, photos, repeat: int) -> None:
    from lap_model.reconstruct import reconstruct, register_photo

    rec = reconstruct(photos, target=1, resolution=128, detect=False, model=model, texture_exclude=(0,))
    crop = prepare_crop(photos[0], rec.resolution)
    times = timed(lambda: register_photo(rec, crop, rec.views[0], rec.lights[0]), repeat)
    print(f"register_photo, 128 px, default steps: median {1e3 * np.median(times):7.0f} ms, "
          f"min {1e3 * min(times):7.0f} ms")


def prepare_crop(image: np.ndarray, resolution: int) -> np.ndarray:
    from lap_model.reconstruct import prepare_photo

    return prepare_photo(image, resolution, detect=False).crop


if __name__ == "__main__":
    main()
