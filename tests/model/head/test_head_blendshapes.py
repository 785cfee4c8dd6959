"""MediaPipe FaceLandmarker's blendshapes as the head's expression, on a real photo."""

from pathlib import Path

import numpy as np

from lap_model.head.arkit import shape_key_names
from lap_model.head.blendshapes import TASK, TASK_SHA256, blendshape_weights
from lap_model.reconstruct import prepare_photo

ASTRONAUT = Path(__file__).resolve().parents[3] / "samples" / "astronaut.png"


def test_the_vendored_task_is_googles_release():
    import hashlib

    assert hashlib.sha256(TASK.read_bytes()).hexdigest() == TASK_SHA256


def test_the_smiling_astronaut_smiles_and_the_grey_crop_has_no_face():
    crop = prepare_photo(str(ASTRONAUT), 128).crop  # the crop the head sees (rec.image)
    weights = blendshape_weights(crop)
    names = shape_key_names()
    assert weights.shape == (51,) and ((weights >= 0) & (weights <= 1)).all()
    assert weights[names.index("mouthSmileLeft")] > 0.5 and weights[names.index("mouthSmileRight")] > 0.5
    assert weights[names.index("eyeBlinkLeft")] < 0.3
    assert blendshape_weights(np.full((128, 128, 3), 0.5, np.float32)) is None
