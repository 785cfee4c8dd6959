"""How much of a known 3-degree offset ``register_photo`` leaves, over several held-out assets
(research/README.md, "Faster collection fits"; the setting of tests/model/test_phototexture_register.py).

    OMP_NUM_THREADS=1 python research/register_spread.py [--identities 1 2 3 4 5 6 7 8]

For each held-out identity: four photos at difficulty 0.3, photo 1 the target at 64 px, photo 0 left
out of the texture; the asset is rendered from photo 0's view moved by (2, -3, 1.5) deg and (0.01,
-0.005) in x, y, its light 0.05 brighter and tinted (1.1, 0.95, 1.0), and registered back from the
unmoved view.  Prints the largest angle error of each, and their median and mean.
"""

import argparse
import dataclasses

import numpy as np
import torch

from lap_model.data.synthetic import SyntheticFaces
from lap_model.reconstruct import Registration, load_model, reconstruct, register_photo, render_registered
from lap_model.results import View


def moved(view: View) -> View:
    rotation = tuple(a + d for a, d in zip(view.rotation_deg, (2.0, -3.0, 1.5), strict=True))
    return View(rotation, (view.translation[0] + 0.01, view.translation[1] - 0.005, view.translation[2]))


def angle_error(faces: SyntheticFaces, model, identity: int) -> float:
    coll = faces.render_collection(faces.heldout_index(identity), 4, 0.3, rng_or_seed=identity)
    photos = [np.ascontiguousarray(im) for im in coll.images]
    rec = reconstruct(photos, target=1, resolution=64, detect=False, model=model, texture_size=128,
                      texture_exclude=(0,))  # fmt: skip
    light = rec.lights[0]
    brighter = dataclasses.replace(light, ambient=min(1.0, light.ambient + 0.05))
    truth = Registration(moved(rec.views[0]), brighter, (1.1, 0.95, 1.0), 0.0, 0.0, 0)
    photo, _ = render_registered(rec, truth)
    found = register_photo(rec, photo, rec.views[0], light)
    return float(np.abs(np.subtract(found.view.rotation_deg, truth.view.rotation_deg)).max())


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--identities", type=int, nargs="+", default=list(range(1, 9)))
    args = parser.parse_args()
    torch.set_num_threads(1)
    faces, model = SyntheticFaces(), load_model()
    errors = [angle_error(faces, model, i) for i in args.identities]
    for identity, error in zip(args.identities, errors, strict=True):
        print(f"identity {identity}: {error:.2f} deg")
    print(f"median {np.median(errors):.2f}, mean {np.mean(errors):.2f} deg")


if __name__ == "__main__":
    main()
