"""The collection fit (lap_model.inference.collection_fit): the personalised face fitted to every photo."""

import numpy as np
import pytest
import torch

from lap_model import metrics
from lap_model.config import CollectionFitConfig
from lap_model.data.synthetic import SyntheticFaces
from lap_model.errors import ConfigError
from lap_model.reconstruct import load_model, reconstruct

torch.set_num_threads(1)


@pytest.fixture(scope="module")
def model():
    return load_model()


def _collection(index: int, photos: int):
    faces = SyntheticFaces()
    coll = faces.render_collection(faces.heldout_index(index), photos, 0.6, rng_or_seed=index)
    return coll, [np.ascontiguousarray(im) for im in coll.images]


def _side(rec, coll) -> float:
    gt = torch.from_numpy(coll.depth_view[rec.target_index])[None]
    pred = torch.from_numpy(rec.depth_view)[None]
    mask = metrics.evaluation_mask(gt, torch.isfinite(pred))
    return float(metrics.side(torch.nan_to_num(pred, nan=1.0), gt, mask)[0]) / metrics.SIDE_TABLE_UNIT


def test_the_fit_lowers_the_photometric_error_and_the_depth_error_of_six_photos(model):
    sides = []
    for index in (21, 22, 23):  # not the collections the fit's settings were chosen on (heldout 10-14)
        coll, photos = _collection(index, 6)
        plain = reconstruct(photos, resolution=64, detect=False, model=model, texture_size=64,
                            collection_fit=False)
        fitted = reconstruct(photos, resolution=64, detect=False, model=model, texture_size=64)
        before, after = fitted.fit_error
        assert after < 0.8 * before, fitted.fit_error
        assert plain.fit_error is None and len(fitted.views) == 6
        assert np.isfinite(fitted.depth).all() and np.abs(fitted.depth - plain.depth).max() < 0.1
        sides.append((_side(plain, coll), _side(fitted, coll)))
    plain_side, fitted_side = np.mean(sides, axis=0)
    assert fitted_side < 0.95 * plain_side, sides


def test_a_z_buffer_kept_for_five_steps_fits_as_well_as_one_drawn_at_every_step(model):
    coll, photos = _collection(25, 4)
    settings = [CollectionFitConfig(zbuffer_every=every) for every in (1, 5)]
    fits = [reconstruct(photos, resolution=64, detect=False, model=model, texture_size=64, collection_fit=fit)
            for fit in settings]  # fmt: skip
    (before_1, after_1), (before_5, after_5) = (rec.fit_error for rec in fits)
    # 1.03 with 0.13.0's 16 x 16 residual grid; the 32 x 32 grid moves further between redraws: on
    # identities 25 / 26 / 27 the error is 6.0 / 0.7 / 3.4 % above the every-step fit's, the depth's
    # SIDE 0.3 / 0.0 / 2.2 % (the depth is what the product keeps)
    assert before_1 == before_5 and after_5 < 1.08 * after_1, (fits[0].fit_error, fits[1].fit_error)
    assert abs(_side(fits[1], coll) - _side(fits[0], coll)) < 0.05 * _side(fits[0], coll)
    with pytest.raises(ConfigError, match="collection fit"):
        CollectionFitConfig(zbuffer_every=0)


def test_the_symmetry_penalty_costs_only_what_the_mirror_image_does_not_share():
    from lap_model.inference.collection_fit import asymmetry_penalty

    cfg = CollectionFitConfig(symmetry_depth=2.0, symmetry_albedo=3.0)
    grid, albedo = torch.rand(1, 1, 8, 8, dtype=torch.float64), torch.rand(1, 3, 6, 6, dtype=torch.float64)
    symmetric = asymmetry_penalty(grid + grid.flip(-1), albedo + albedo.flip(-1), cfg)
    assert float(symmetric) == 0.0
    expected = 2.0 * (grid - grid.flip(-1)).square().mean() + 3.0 * (albedo - albedo.flip(-1)).abs().mean()
    torch.testing.assert_close(asymmetry_penalty(grid, albedo, cfg), expected)
    off = CollectionFitConfig(symmetry_depth=0, symmetry_albedo=0)
    assert float(asymmetry_penalty(grid, albedo, off)) == 0.0
    with pytest.raises(ConfigError, match="collection fit"):
        CollectionFitConfig(symmetry_albedo=-1.0)


def test_the_symmetric_fit_is_closer_to_the_truth_than_the_fit_without_it(model):
    sides = []
    for index in (25, 26):  # not the tuning identities (synthetic_confirm, the ICT tuning set)
        coll, photos = _collection(index, 6)
        fits = [reconstruct(photos, resolution=64, detect=False, model=model, texture_size=64,
                            collection_fit=CollectionFitConfig(symmetry_depth=w, symmetry_albedo=w))
                for w in (0.0, 0.1)]  # fmt: skip
        sides.append([_side(rec, coll) for rec in fits])
    plain, symmetric = np.mean(sides, axis=0)
    assert symmetric < plain, sides


def test_the_fit_needs_three_photos_and_can_be_tuned_or_turned_off(model):
    _, photos = _collection(24, 3)
    pair = reconstruct(photos[:2], resolution=64, detect=False, model=model, texture_size=64)
    assert pair.fit_error is None
    short = CollectionFitConfig(steps=5)
    rec = reconstruct(photos, resolution=64, detect=False, model=model, texture_size=64, collection_fit=short)
    assert rec.fit_error is not None and rec.fit_error[1] < rec.fit_error[0]
    with pytest.raises(ConfigError, match="collection_fit"):
        reconstruct(photos, resolution=64, detect=False, model=model, collection_fit="yes")
    with pytest.raises(ConfigError, match="collection fit"):
        CollectionFitConfig(min_photos=1)


def test_photos_left_out_of_the_texture_are_placed_but_never_shape_the_face(model):
    from lap_model.inference.collection_fit import fit_collection
    from lap_model.inference.face_region import canonical_face_mask
    from lap_model.phototexture import render_photo

    _, photos = _collection(25, 4)
    kwargs = dict(resolution=64, detect=False, model=model, texture_size=64, target=1)
    plain = reconstruct(photos, collection_fit=False, **kwargs)
    fitted = reconstruct(photos, texture_exclude=(0,), **kwargs)
    assert fitted.fit_error is not None  # three photos shape the face
    assert fitted.views[0] != plain.views[0] and fitted.lights[0] != plain.lights[0]  # photo 0 placed
    # the face the three shape is exactly the face without photo 0 in the fit at all
    out, tensor = _forward(model, photos, target=1)
    face, renderer, cfg = canonical_face_mask(64), model.model.cfg.renderer, CollectionFitConfig(steps=20)
    alone = fit_collection(out, tensor, face, renderer, cfg, keep=[1, 2, 3])
    placed = fit_collection(out, tensor, face, renderer, cfg, keep=[1, 2, 3], place=[0])
    assert torch.allclose(alone.residual, placed.residual, atol=1e-6)
    assert torch.allclose(alone.view[1:], placed.view[1:], atol=1e-6)
    assert torch.equal(alone.view[0], out.view[0, 0]) and not torch.equal(placed.view[0], out.view[0, 0])
    # placing it is what makes the left-out photo line up with the asset: rendered from its placed view
    # it is closer to itself than from the networks' view of it
    truth, errors = photos[0], []
    for view, light in ((fitted.views[0], fitted.lights[0]), (plain.views[0], plain.lights[0])):
        image, covered = render_photo(fitted.texture, fitted.texture_normal, fitted.depth, fitted.face_mask,
                                      light, view, fitted.fov_deg, fitted.rot_center_depth)  # fmt: skip
        region = covered & (fitted.face_mask > 0.5)
        errors.append(np.abs(image - truth)[region].mean())
    assert errors[0] < 0.9 * errors[1], errors
    two_left = reconstruct(photos, texture_exclude=(0, 2), **kwargs)
    assert two_left.fit_error is None


def test_the_fit_finds_each_photos_distance_to_the_camera(model):
    """The networks predict no depth shift (z range 0); the synthetic photos are up to 4 % nearer or
    farther than the target, and the fit finds that, relative to the target (whose z is 0)."""
    correlations = []
    for index in (21, 23, 25):
        coll, photos = _collection(index, 6)
        rec = reconstruct(photos, target=1, resolution=64, detect=False, model=model, texture_size=64)
        fitted = np.array([v.translation[2] for v in rec.views])
        true = coll.translations[:, 2] - coll.translations[1, 2]
        assert fitted[1] == 0.0 and np.abs(fitted).max() > 0.005
        correlations.append(np.corrcoef(fitted, true)[0, 1])
    assert np.mean(correlations) > 0.5, correlations


def test_an_occluder_in_one_photo_barely_moves_the_robust_fit(model):
    """A skin-coloured patch over one photo's mouth (a hand): the Cauchy-weighted error lets the views
    and the depth stay near where the clean collection puts them; the plain absolute error follows it."""
    import cv2

    from lap_model.inference.collection_fit import fit_collection
    from lap_model.inference.face_region import canonical_face_mask

    face, renderer = canonical_face_mask(64), model.model.cfg.renderer
    inside = torch.from_numpy(face > 0.5)
    moved = {0.0: [], 4.0: []}
    for index in (26, 27):  # not collections the weighting was chosen on (heldout 10-19)
        _, photos = _collection(index, 4)
        hand = np.zeros((64, 64), np.uint8)
        cv2.ellipse(hand, (32, 44), (14, 9), 0, 0, 360, 1, -1)
        occluded = [p.copy() for p in photos]
        occluded[2][hand > 0] = (0.9, 0.75, 0.6)
        for robust in moved:
            cfg = CollectionFitConfig(robust=robust)
            clean, hidden = (fit_collection(*_forward(model, ph, target=1), face, renderer, cfg)
                             for ph in (photos, occluded))  # fmt: skip
            views = float((hidden.view[:, :3] - clean.view[:, :3]).abs().max())
            depth = float((hidden.depth_residual(64) - clean.depth_residual(64)).abs()[0][inside].mean())
            moved[robust].append((views, depth))
    plain, robust = np.mean(moved[0.0], axis=0), np.mean(moved[4.0], axis=0)
    assert (robust < 0.6 * plain).all(), moved


def _forward(model, photos, target: int):
    """(LAPOutput, photos (1, N, 3, 64, 64) in [-1, 1]) of the networks alone."""
    from lap_model.reconstruct import predict

    stacked = np.stack([p.transpose(2, 0, 1) for p in photos]).astype(np.float32)
    tensor = torch.from_numpy(stacked)[None] * 2 - 1
    with torch.inference_mode():
        return predict(model, tensor, target, 64), tensor


def test_lap_eval_runs_the_collection_fit_when_asked(tmp_path, model):
    from lap_model import evaluate as E
    from lap_model.data.evalset import write_synthetic_evalset

    root = write_synthetic_evalset(tmp_path, "tiny", SyntheticFaces(seed=0), identities=1,
                                   photos_per_identity=4, difficulty=0.6)  # fmt: skip
    plain = E.evaluate(model.model, root, n_photos=4)
    fitted = E.evaluate(model.model, root, n_photos=4, collection_fit=CollectionFitConfig())
    assert plain.count == fitted.count == 4
    # it ran, and stays in the networks' neighbourhood (not every collection gains; this one went from
    # 0.484 to 0.506 with 0.6's plain error and goes to 0.367 with 0.7's robust one; the mean over 30
    # is in docs/model.md)
    assert fitted.side[0] != plain.side[0] and abs(fitted.side[0] - plain.side[0]) < 0.35 * plain.side[0]
