"""The landmark prior (lap_model.prior) and the model standing on it."""

import numpy as np
import pytest
import torch

from lap_model import camera
from lap_model import prior as P
from lap_model.config import ModelConfig, PriorConfig, RendererConfig
from lap_model.data.synthetic import SyntheticFaces
from lap_model.landmarker import find_landmarks
from lap_model.model import LAPModel, apply_border
from lap_model.renderer.camera import euler_to_rotation

CFG = RendererConfig()


def _pixel3d(points_cam: np.ndarray, size: int) -> np.ndarray:
    """Camera points -> (u, v, w) pixel-3D, as MediaPipe reports landmarks (w = (z - 1) f)."""
    f, c = camera.focal_length(size), (size - 1) / 2
    return np.stack([points_cam[:, 0] / points_cam[:, 2] * f + c, points_cam[:, 1] / points_cam[:, 2] * f + c,
                     (points_cam[:, 2] - 1) * f], 1)  # fmt: skip


def test_euler_decomposition_inverts_the_renderers_rotation():
    rng = np.random.default_rng(0)
    for angles in rng.uniform(-50, 50, (20, 3)):
        r = euler_to_rotation(torch.tensor(np.radians(angles))[None])[0].numpy()
        assert np.allclose(P.rotation_to_euler_deg(r), angles, atol=1e-6)


def test_the_reference_frames_itself_exactly():
    ref = P.reference_landmarks()
    a = P.frame_landmarks(ref)
    assert np.allclose(a.rotation, np.eye(3), atol=1e-9) and abs(a.scale - 1) < 1e-9
    assert np.allclose(a.centre, [31.5, 31.5, 0.0], atol=1e-6)
    oval = np.linalg.norm(ref[454, :2] - ref[234, :2]) / 63
    assert abs(oval - camera.FRAMING_OVAL_WIDTH) < 0.01


def test_exact_landmarks_of_a_posed_photo_give_its_pose_and_canonical_shape():
    faces = SyntheticFaces(seed=0)
    index = faces.heldout_index(1)
    photo = faces.render_photo(index, 5, 0.8)
    exact = _pixel3d(photo.vertices[:468], 64)
    prior = P.photo_prior(exact, 64, CFG)
    pose = prior.view[:3] * CFG.xyz_rotation_range_deg
    # the identity's own shape and its brows differ from the mean face: a degree or two of pitch
    assert np.abs(pose - photo.params.rotation_deg).max() < 2.5, (pose, photo.params.rotation_deg)
    shift = prior.view[3:5] * CFG.xy_translation_range
    assert np.abs(shift - photo.params.translation[:2]).max() < 0.01
    canonical = _pixel3d(faces.identity(index).canonical_vertices()[:468], 64)
    # expression moves the mouth and brows, and the pose is off by the degree above; the face still
    # lands within about a pixel of the identity's canonical landmarks
    assert np.median(np.linalg.norm(prior.landmarks[:, :2] - canonical[:, :2], axis=1)) < 1.2  # px at 64


def test_prior_depth_is_smooth_past_the_mesh_and_recedes_to_the_border():
    prior = P.photo_prior(None, 64, CFG)
    assert not prior.found and np.isfinite(prior.depth).all()
    inside = P.rasterize_landmarks(prior.landmarks, CFG)[0]
    assert np.allclose(prior.depth[prior.mask], inside[prior.mask])
    outside = ~prior.mask[:, 1:] | ~prior.mask[:, :-1]
    step = np.abs(np.diff(prior.depth, axis=1))[outside].max()
    assert step < 0.02  # no cliff past the mesh (the face's relief is ~0.1)
    assert abs(prior.depth[0, 0] - CFG.border_depth) < 1e-3 and prior.depth[prior.mask].min() < 0.95


def test_median_aggregation_ignores_one_wild_photo():
    ref = P.reference_landmarks()
    good = [P.PhotoPrior(True, ref + 0.1 * k, np.zeros(6), None, None) for k in range(4)]
    wild = P.PhotoPrior(True, ref + np.array([0, 0, 30.0]), np.zeros(6), None, None)
    agg = P.aggregate_landmarks(np.stack([p.landmarks for p in good + [wild]]), np.ones(5, bool))
    assert np.abs(agg - ref).max() < 0.35
    lost = P.PhotoPrior(False, ref + 50.0, np.zeros(6), None, None)
    agg2 = P.aggregate_landmarks(np.stack([p.landmarks for p in good[:1] + [lost]]), np.array([True, False]))
    assert np.allclose(agg2, good[0].landmarks)


def test_mediapipe_prior_of_a_synthetic_photo_is_near_its_ground_truth():
    faces = SyntheticFaces(seed=0)
    index = faces.heldout_index(2)
    photo = faces.render_photo(index, 1, 0.5)
    marks = find_landmarks(photo.image)[0]
    prior = P.photo_prior(marks, 64, CFG)
    gt = faces.identity(index).canonical_depth
    both = np.isfinite(gt) & prior.mask
    d = np.log(prior.depth[both]) - np.log(gt[both])
    assert both.sum() > 1000 and np.sqrt(np.var(d)) < 0.012  # SIDE below 1.2e-2 in the canonical frame


def test_an_untrained_prior_model_reproduces_the_prior_and_its_pose():
    model = LAPModel(ModelConfig()).eval()
    faces = SyntheticFaces(seed=0)
    collection = faces.render_collection(faces.heldout_index(3), 3, 0.5)
    priors = [P.photo_prior(find_landmarks(im)[0], 64, CFG) for im in collection.images]
    sp = P.set_prior(priors, CFG)
    inputs = P.prior_tensors([sp])
    photos = torch.from_numpy(collection.images.transpose(0, 3, 1, 2))[None] * 2 - 1
    with torch.no_grad():
        out = model(photos, prior=inputs, render_set=False)
    expected = apply_border(torch.from_numpy(sp.depth)[None], CFG)
    assert torch.allclose(out.canon_depth, expected, atol=1e-6)
    assert torch.allclose(out.view, inputs.view, atol=1e-6)
    assert model.depth_encoder.stages[0][0].in_channels == 5


def test_without_the_prior_the_model_is_paper_pure_and_ignores_a_prior():
    model = LAPModel(ModelConfig(prior="none")).eval()
    assert model.depth_encoder.stages[0][0].in_channels == 3 and not model.uses_prior
    photos = torch.rand(1, 2, 3, 64, 64) * 2 - 1
    with torch.no_grad():
        a = model(photos, render_set=False)
        mean_face = P.prior_tensors([P.set_prior([P.photo_prior(None, 64, CFG)] * 2, CFG)])
        b = model(photos, render_set=False, prior=mean_face)
    assert torch.equal(a.canon_depth, b.canon_depth)


def test_view_residual_is_bounded_and_can_be_switched_off():
    cfg = ModelConfig(landmark_prior=PriorConfig(view=False))
    model = LAPModel(cfg)
    assert model.view_net.net[-1].weight.abs().sum() > 0  # not a residual: a normally initialised net
    with pytest.raises(Exception, match="model.prior"):
        ModelConfig(prior="bfm")


def test_lap_eval_gives_a_prior_model_its_photos_landmarks(tmp_path, monkeypatch):
    from lap_model import evaluate as E
    from lap_model.data.evalset import write_synthetic_evalset

    root = write_synthetic_evalset(tmp_path, "tiny", SyntheticFaces(seed=0), identities=2,
                                   photos_per_identity=2, difficulty=0.5)  # fmt: skip
    model = LAPModel(ModelConfig()).eval()  # untrained: it reproduces whatever prior it is given
    with_landmarks = E.evaluate(model, root)
    monkeypatch.setattr(E, "_landmarks", lambda samples: [None] * len(samples))
    mean_face_only = E.evaluate(model, root)
    assert with_landmarks.side[0] < 0.9 * mean_face_only.side[0]  # 0.78 against 0.95 when written


def _set_inputs(index: int, photos: int):
    faces = SyntheticFaces(seed=0)
    images = faces.render_collection(faces.heldout_index(index), photos, 0.5).images
    priors = [P.photo_prior(find_landmarks(im)[0], 64, CFG) for im in images]
    photos_t = torch.from_numpy(images.transpose(0, 3, 1, 2))[None] * 2 - 1
    return photos_t, P.prior_tensors([P.set_prior(priors, CFG)])


def test_the_pixel_aligned_residual_starts_at_zero_and_learns_per_pixel():
    """Untrained, a model with the pixel-aligned residual reproduces the prior; one gradient step on a
    per-pixel target moves its residual, pixel by pixel (the unwrapped photo is an input, not a path
    for gradients into the views)."""
    torch.manual_seed(0)
    model = LAPModel(ModelConfig(landmark_prior=PriorConfig(pixel_residual=True)))
    photos, inputs = _set_inputs(5, 3)
    out = model.eval()(photos, prior=inputs, render_set=False)
    expected = apply_border(inputs.depth, CFG)
    assert torch.allclose(out.canon_depth, expected, atol=1e-6)
    unwrapped = P.pixel_residual_inputs(photos, inputs, inputs.view, CFG)
    assert unwrapped.shape == (1, 3, 7, 64, 64)
    visible = unwrapped[0, :, 3] > 0
    assert 0.3 < float(visible.float().mean()) < 1.0  # the face is seen; the image corners are not
    loss = out.canon_depth[:, 20:40, 20:40].mean()
    loss.backward()
    assert model.pixel_residual.head.weight.grad.abs().sum() > 0
    assert model.view_net.net[-1].weight.grad is None or model.view_net.net[-1].weight.grad.abs().sum() == 0


def test_a_weight_file_without_the_pixel_residual_loads_as_it_was():
    from lap_model.config import model_config_from_stored, to_dict

    stored = to_dict(ModelConfig())
    del stored["landmark_prior"]["pixel_residual"]
    assert model_config_from_stored(stored).landmark_prior.pixel_residual is False
    plain = LAPModel(model_config_from_stored(stored))
    assert not hasattr(plain, "pixel_residual")


def test_lap_eval_compare_scores_every_row_on_the_same_targets_with_extra_rows(tmp_path, capsys):
    import json

    from lap_model import evaluate as E
    from lap_model.data.evalset import write_synthetic_evalset

    root = write_synthetic_evalset(tmp_path, "tiny", SyntheticFaces(seed=0), identities=1,
                                   photos_per_identity=2, difficulty=0.5)  # fmt: skip
    out = tmp_path / "table.json"
    assert E.main([str(root), "--compare", "--extra", "lap-noprior", "--json", str(out)]) == 0
    rows = json.loads(out.read_text())
    names = [r["name"] for r in rows]
    assert names[0] == "MediaPipe face mesh alone" and names[-1] == "lap-noprior, 1 photo"
    assert len({r["count"] for r in rows}) == 1 and rows[0]["count"] == 2
    assert all(0.0 < r["side_x1e2"][0] < 5.0 and 0.0 < r["coverage"] <= 1.0 for r in rows)
    assert "| lap-noprior, 1 photo |" in capsys.readouterr().out


def test_lap_eval_compare_takes_several_sets_full_extra_rows_and_parallel_jobs(tmp_path, capsys):
    """The cross-generator protocol's command: one table per held-out set (the canonical-mesh and the
    ICT generator's), a second model at every count, and forked workers that change nothing."""
    import json

    from lap_model import evaluate as E
    from lap_model.config import SyntheticConfig
    from lap_model.data.evalset import write_synthetic_evalset
    from lap_model.data.ict import IctFaces

    canonical = write_synthetic_evalset(tmp_path, "canonical", SyntheticFaces(seed=0), identities=1,
                                        photos_per_identity=3, difficulty=0.5)  # fmt: skip
    ict = write_synthetic_evalset(tmp_path, "ict", IctFaces(SyntheticConfig(), seed=0), identities=1,
                                  photos_per_identity=3, difficulty=0.5)  # fmt: skip
    tables = []
    for jobs in ("1", "2"):
        out = tmp_path / f"tables{jobs}.json"
        argv = [str(canonical), str(ict), "--compare", "--counts", "1", "2",
                "--full-extra", "lap-prior-0.2.0", "--jobs", jobs, "--json", str(out)]  # fmt: skip
        assert E.main(argv) == 0
        tables.append(json.loads(out.read_text()))
    assert tables[0] == tables[1]
    assert set(tables[0]) == {str(canonical), str(ict)}
    rows = tables[0][str(ict)]["rows"]
    names = [r["name"] for r in rows]
    assert "lap-prior-0.2.0, 1 photo(s)" in names and "lap-prior-0.2.0, 2 photo(s)" in names
    assert all(r["count"] == 3 for r in rows)
    manifest = json.loads((ict / "manifest.json").read_text())
    assert manifest["generator"] == "lap_model.data.ict.IctFaces"
    assert f"## {ict}" in capsys.readouterr().out
