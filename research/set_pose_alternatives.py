"""Can a photo set give better landmark poses than each photo alone?  Pose errors against the
generator's poses of a held-out synthetic set, for the per-photo pose in use and three set-based ones.

    python scripts/make_testset.py runs/testset
    python research/set_pose_alternatives.py runs/testset/synthetic_heldout

Rows (pitch, yaw, roll in degrees; mean and rms over every photo with landmarks):

* **per photo (in use)**: :func:`lap_model.prior.frame_landmarks`, the 3D similarity (Umeyama) of the
  photo's rigid MediaPipe landmarks onto the canonical mesh.
* **set template, 3D**: the same alignment onto the set's aggregated canonical landmarks (the median
  the prior rasterises) instead of the mean mesh.
* **set template, 2D**: a weak-perspective fit of the photo's 2D landmarks alone (MediaPipe's x, y,
  not its guessed z) to that template: an affine 2x3 map by least squares, projected onto a scaled
  rotation.
* **bundle adjustment, 2D**: the template and the set's poses refined together from the 2D landmarks
  (alternating: every point by least squares from all views, tied to the template with weight
  ``--tie``; every pose as above), then turned back onto the template's frame.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from lap_model import prior as P

C0 = np.array([(P.PRIOR_SIZE - 1) / 2] * 2 + [0.0])


def weak_perspective_pose(template: np.ndarray, points: np.ndarray, use: np.ndarray):
    """(R (3, 3), s, t (2,)) with points[:, :2] ~ s R[:2] (template - C0) + t over ``use``."""
    x = template[use] - C0
    y = points[use, :2]
    affine = np.linalg.lstsq(x - x.mean(0), y - y.mean(0), rcond=None)[0].T
    u, sv, vt = np.linalg.svd(affine, full_matrices=False)
    rows = u @ vt
    rotation = np.stack([rows[0], rows[1], np.cross(rows[0], rows[1])])
    scale = float(sv.mean())
    return rotation, scale, y.mean(0) - scale * rows @ x.mean(0)


def triangulate(poses: list, points: list, template: np.ndarray, tie: float) -> np.ndarray:
    """(468, 3) every landmark by least squares from all views' 2D positions, tied to ``template``."""
    lhs, rhs = tie * np.eye(3), tie * template.copy()
    for (rotation, scale, shift), p in zip(poses, points, strict=True):
        a = scale * rotation[:2]
        lhs += a.T @ a
        rhs += (p[:, :2] - shift + a @ C0) @ a
    return np.linalg.solve(lhs, rhs.T).T


def bundle_adjusted(template: np.ndarray, points: list, use: np.ndarray, tie: float, rounds: int) -> list:
    poses = [weak_perspective_pose(template, p, use) for p in points]
    shape = template
    for _ in range(rounds):
        shape = triangulate(poses, points, template, tie)
        poses = [weak_perspective_pose(shape, p, use) for p in points]
    gauge = P.umeyama_rotation(template[use] - C0, shape[use] - C0)  # shape ~ gauge @ template
    return [rotation @ gauge for rotation, _, _ in poses]


def set_errors(points: list, truths: list, tie: float, rounds: int) -> dict[str, list]:
    rigid = P.rigid_landmarks()
    alignments = [P.frame_landmarks(p) for p in points]
    template = np.median(np.stack([P.to_canonical(p, a) for p, a in zip(points, alignments, strict=True)]), 0)
    rotations = {
        "per photo (in use)": [a.rotation for a in alignments],
        "set template, 3D": [P.umeyama_rotation(template[rigid], p[rigid]) for p in points],
        "set template, 2D": [weak_perspective_pose(template, p, rigid)[0] for p in points],
        "bundle adjustment, 2D": bundle_adjusted(template, points, rigid, tie, rounds),
    }
    return {k: [P.rotation_to_euler_deg(r) - t for r, t in zip(v, truths, strict=True)]
            for k, v in rotations.items()}


def main(argv=None) -> int:
    from lap_model.data.evalset import group_by_identity as _group_by_identity
    from lap_model.data.evalset import read_evalset
    from lap_model.landmarker import find_landmarks

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("dataset", type=Path, help="a set written by scripts/make_testset.py")
    parser.add_argument("--tie", type=float, default=1.0, help="bundle adjustment: weight of the template")
    parser.add_argument("--rounds", type=int, default=10)
    args = parser.parse_args(argv)
    manifest = json.loads((args.dataset / "manifest.json").read_text())["photos"]
    truth = {(p["identity"], p["name"]): np.array(p["pose_deg"]) for p in manifest}
    errors: dict[str, list] = {}
    for _, photos in sorted(_group_by_identity(read_evalset(args.dataset)).items()):
        points, truths = [], []
        for photo in photos:
            found = find_landmarks(photo.image)
            if found:
                points.append(np.asarray(found[0], np.float64)[:468] * (P.PRIOR_SIZE / photo.image.shape[0]))
                truths.append(truth[(Path(photo.identity).name, photo.name)])
        for k, v in set_errors(points, truths, args.tie, args.rounds).items():
            errors.setdefault(k, []).extend(v)
    for name, values in errors.items():
        e = np.array(values)
        print(f"{name:24s} pitch/yaw/roll error deg: mean {np.round(e.mean(0), 2)}, "
              f"rms {np.round(np.sqrt((e ** 2).mean(0)), 2)} ({len(e)} photos)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
