"""How far the predicted views are from the true poses of a held-out synthetic set, beside the landmark
poses they start from (both in the same run).

    python scripts/make_testset.py runs/testset
    python research/pose_errors.py runs/testset/synthetic_heldout [--checkpoint C | --weights W]

Each photo is reconstructed alone (a set of one, its own MediaPipe landmarks as its prior).  Prints
the mean and rms error in degrees of pitch, yaw and roll for the landmark pose (``prior.view``) and
the model's view, against the generator's pose in the set's manifest.json.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np
import torch


def pose_errors(model, root: Path, max_identities: int | None) -> tuple[np.ndarray, np.ndarray]:
    """(landmark pose errors, model view errors), each (photos, 3) degrees."""
    from lap_model.data.evalset import group_by_identity as _group_by_identity
    from lap_model.data.evalset import read_evalset
    from lap_model.landmarker import find_landmarks
    from lap_model.metrics import network_input as _to_tensor
    from lap_model.prior import inputs_for

    photos = json.loads((root / "manifest.json").read_text())["photos"]
    truth = {(p["identity"], p["name"]): p["pose_deg"] for p in photos}
    cfg = model.cfg.renderer
    landmark, ours = [], []
    groups = _group_by_identity(read_evalset(root))
    for ident in sorted(groups)[:max_identities]:
        for photo in groups[ident]:
            found = find_landmarks(photo.image)
            prior = inputs_for([found[0] if found else None], photo.image.shape[0], cfg)
            with torch.no_grad():
                out = model(_to_tensor(photo.image)[None, None], prior=prior, render_set=False)
            pose = np.array(truth[(Path(photo.identity).name, photo.name)])
            landmark.append(prior.view[0, 0, :3].numpy() * cfg.xyz_rotation_range_deg - pose)
            ours.append(out.view[0, 0, :3].numpy() * cfg.xyz_rotation_range_deg - pose)
    return np.array(landmark), np.array(ours)


def main(argv=None) -> int:
    from lap_model.compare import load_row_model

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("dataset", type=Path, help="a set written by scripts/make_testset.py")
    p.add_argument("--checkpoint", default=None)
    p.add_argument("--weights", default=None)
    p.add_argument("--max-identities", type=int, default=20)
    args = p.parse_args(argv)
    torch.set_num_threads(2)
    model = load_row_model(args.weights, args.checkpoint).eval()
    landmark, ours = pose_errors(model, args.dataset, args.max_identities)
    for name, errors in (("landmark pose", landmark), ("model view", ours)):
        mean, rms = errors.mean(0), np.sqrt((errors**2).mean(0))
        print(f"{name:14s} error (pitch, yaw, roll) deg: mean {np.round(mean, 2)}, rms {np.round(rms, 2)} "
              f"({len(errors)} photos)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
