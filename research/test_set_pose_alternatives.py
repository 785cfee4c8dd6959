"""The set-based pose fits of ``set_pose_alternatives.py`` (research: run with ``pytest research``;
the product's suite, ``tests/``, does not collect it)."""

import importlib.util
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent


def _script(name: str):
    spec = importlib.util.spec_from_file_location(name, HERE / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_set_pose_fits_recover_an_exact_pose_from_clean_landmarks():
    from lap_model import prior as P
    from lap_model.camera import rotation_matrix

    poses = _script("set_pose_alternatives")
    template = P.reference_landmarks()
    rigid = P.rigid_landmarks()
    truths, points = [], []
    for angles in ([5.0, -20.0, 3.0], [-8.0, 30.0, -2.0], [2.0, 5.0, 10.0]):
        rotation = rotation_matrix(angles)
        points.append(1.1 * (template - poses.C0) @ rotation.T + np.array([30.0, 33.0, 0.0]))
        truths.append(np.array(angles))
        assert np.allclose(P.rotation_to_euler_deg(rotation), angles)  # the convention, checked
    fitted, scale, _ = poses.weak_perspective_pose(template, points[0], rigid)
    assert np.allclose(P.rotation_to_euler_deg(fitted), truths[0], atol=0.05) and abs(scale - 1.1) < 1e-3
    errors = poses.set_errors(points, truths, tie=1.0, rounds=5)
    assert set(errors) == {"per photo (in use)", "set template, 3D", "set template, 2D",
                           "bundle adjustment, 2D"}
    for name, values in errors.items():
        assert np.abs(np.array(values)).max() < 0.3, name
