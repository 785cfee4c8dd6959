"""Which side is MediaPipe's "Left"?  ICT heads with one side's shape on, rendered by the second
generator, read by FaceLandmarker's blendshapes.

    python research/left_right.py [--identities 6] [--size 256]

ICT-FaceKit's ``_L`` shapes move the subject's left side (the template's +x, checked here on the
deltas).  Each identity is rendered from the front, neutral but for one shape at 1.0 (``eyeBlink_L``,
``eyeBlink_R``, ``mouthSmile_L``, ``mouthSmile_R``), and MediaPipe's score for the ARKit key of each
side is printed: if MediaPipe's ``eyeBlinkLeft`` is high when ICT's ``eyeBlink_L`` is on, MediaPipe's
Left is the subject's left, as the head's mapping (``lap_model/head/arkit.py``) takes it.
"""

from __future__ import annotations

import argparse
from dataclasses import replace

import numpy as np

from lap_model.camera import view_transform
from lap_model.config import SyntheticConfig
from lap_model.data.head import template_to_camera
from lap_model.data.ict import IctFaces
from lap_model.data.ict_topology import ict_basis
from lap_model.head.arkit import shape_key_names
from lap_model.head.blendshapes import blendshape_weights

SHAPES = {"eyeBlink_L": ("eyeBlinkLeft", "eyeBlinkRight"), "eyeBlink_R": ("eyeBlinkLeft", "eyeBlinkRight"),
          "mouthSmile_L": ("mouthSmileLeft", "mouthSmileRight"),
          "mouthSmile_R": ("mouthSmileLeft", "mouthSmileRight")}  # fmt: skip


def side_of_shape(name: str) -> float:
    """The mean template x (+: the subject's left) of the vertices an ICT shape moves, weighted by how far."""
    basis = ict_basis()
    delta = np.linalg.norm(basis.expression[basis.names.index(name)], axis=1)
    return float((basis.neutral[:, 0] * delta).sum() / delta.sum())


def frontal_photo(faces: IctFaces, index: int, shape: str) -> np.ndarray:
    identity = faces.identity(index)
    rng = faces.photo_generators(index, 0)
    params = faces.photo_params(rng, 0.0)
    weights = np.zeros(len(ict_basis().names))
    weights[ict_basis().names.index(shape)] = 1.0
    params = replace(params, rotation_deg=(0.0, 0.0, 0.0), translation=(0.0, 0.0, 0.0), shape_weights=weights)
    canonical = template_to_camera(faces.posed(identity, params), identity.scale, identity.offset)
    cam = view_transform(canonical, params.rotation_deg, params.translation)
    backdrop = np.full((faces.size, faces.size, 3), 0.5, np.float32)
    return np.clip(faces.render(identity, cam, params.light, backdrop).colour, 0, 1)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--identities", type=int, default=6)
    parser.add_argument("--size", type=int, default=256)
    args = parser.parse_args()
    faces = IctFaces(SyntheticConfig(image_size=args.size, generator="ict"), seed=0)
    names = shape_key_names()
    for shape, keys in SHAPES.items():
        print(f"{shape}: moves template x {side_of_shape(shape):+.2f} cm (+: the subject's left)")
        rows = []
        for k in range(args.identities):
            weights = blendshape_weights(frontal_photo(faces, faces.heldout_index(k), shape))
            if weights is not None:
                rows.append([weights[names.index(key)] for key in keys])
        rows = np.array(rows)
        print(f"  MediaPipe on {len(rows)} of {args.identities} faces: " + ", ".join(
            f"{key} {rows[:, i].mean():.2f}" for i, key in enumerate(keys)))  # fmt: skip


if __name__ == "__main__":
    main()
