"""The developer scripts' own functions (the scripts are run by hand; their maths is tested here)."""

import importlib.util
from pathlib import Path

import numpy as np
import torch

ROOT = Path(__file__).resolve().parents[1]


def _script(name: str):
    spec = importlib.util.spec_from_file_location(name, ROOT / "scripts" / f"{name}.py")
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


def test_graft_run_starts_from_a_weights_file(tmp_path):
    from lap_model.train import CHECKPOINT_NAME, CheckpointIO
    from lap_model.weights import load_model_file

    graft = _script("graft_run")
    shipped = ROOT / "lap_model" / "weights" / "lap_default.safetensors"
    assert graft.main([str(shipped), str(ROOT / "configs" / "ship_prior_setview.json"), str(tmp_path)]) == 0
    state, _, _, _ = CheckpointIO.load(tmp_path / CHECKPOINT_NAME)
    source, _ = load_model_file(shipped)
    assert set(source) <= set(state)
    assert all(torch.equal(state[k], v) for k, v in source.items())


def test_registered_psnr_forgives_a_small_shift_and_gain_psnr_a_gain():
    import cv2

    measure = _script("measure_texture")
    rng = np.random.default_rng(0)
    truth = cv2.GaussianBlur(rng.uniform(0.2, 0.8, (64, 64, 3)).astype(np.float32), (0, 0), 2)
    mask = np.zeros((64, 64), bool)
    mask[8:-8, 8:-8] = True
    assert measure.gain_psnr(truth * np.float32([0.8, 1.1, 0.9]), truth, mask) > 60
    moved = np.roll(truth, 1, axis=0)  # one texel down
    plain, registered = measure.gain_psnr(moved, truth, mask), measure.registered_psnr(moved, truth, mask)
    assert registered > plain + 10 and registered > 45, (plain, registered)


def test_pool_heldout_pools_disjoint_sets_with_a_bootstrap_interval(tmp_path, capsys):
    import json

    import pytest

    pool = _script("pool_heldout")
    assert pool.bootstrap_interval([0.7] * 8) == pytest.approx((0.7, 0.7))
    rng = np.random.default_rng(1)
    values = rng.normal(0.76, 0.05, 200)
    low, high = pool.bootstrap_interval(values)
    half = 1.96 * values.std() / np.sqrt(len(values))  # the normal interval, for comparison
    assert low < values.mean() < high and abs((high - low) / 2 - half) < 0.2 * half

    def run(path, collections, ssim):
        scores = {"albedo_psnr": [26.0] * len(collections), "heldout_ssim": ssim}
        path.write_text(json.dumps({"model": "m", "collections": collections, "ours": scores,
                                    "reference": scores}))  # fmt: skip
        return str(path)

    a = run(tmp_path / "a.json", [0, 1], [0.70, 0.74])
    b = run(tmp_path / "b.json", [5, 6, 7, 8], [0.80, 0.78, 0.76, 0.82])
    rows = pool.summary_rows(pool.load_sets([a, b]), 500)
    assert [(r["name"], r["n"]) for r in rows] == [("0-1", 2), ("5-8", 4), ("pooled", 6)]
    assert rows[-1]["heldout_ssim"][0] == pytest.approx(np.mean([0.70, 0.74, 0.80, 0.78, 0.76, 0.82]))
    clash = run(tmp_path / "c.json", [1, 2], [0.7, 0.7])
    assert pool.main([a, clash]) == 2 and "collection 1" in capsys.readouterr().err
    assert pool.main([a, b]) == 0 and "pooled" in capsys.readouterr().out
