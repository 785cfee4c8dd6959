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


def test_photos_left_out_of_the_texture_are_left_out_of_the_fit(model):
    _, photos = _collection(25, 4)
    kwargs = dict(resolution=64, detect=False, model=model, texture_size=64, target=1)
    plain = reconstruct(photos, collection_fit=False, **kwargs)
    fitted = reconstruct(photos, texture_exclude=(0,), collection_fit=CollectionFitConfig(steps=20), **kwargs)
    assert fitted.fit_error is not None  # three photos take part
    assert fitted.views[0] == plain.views[0] and fitted.lights[0] == plain.lights[0]
    assert fitted.views[2] != plain.views[2]
    two_left = reconstruct(photos, texture_exclude=(0, 2), **kwargs)
    assert two_left.fit_error is None


def test_lap_eval_runs_the_collection_fit_when_asked(tmp_path, model):
    from lap_model import evaluate as E
    from lap_model.data.evalset import write_synthetic_evalset

    root = write_synthetic_evalset(tmp_path, "tiny", SyntheticFaces(seed=0), identities=1,
                                   photos_per_identity=4, difficulty=0.6)  # fmt: skip
    plain = E.evaluate(model.model, root, n_photos=4)
    fitted = E.evaluate(model.model, root, n_photos=4, collection_fit=CollectionFitConfig())
    assert plain.count == fitted.count == 4
    # it ran (not every collection gains: this one goes from 0.484 to 0.506; the mean over 30 does,
    # docs/model.md), and stays near the networks' answer
    assert fitted.side[0] != plain.side[0] and abs(fitted.side[0] - plain.side[0]) < 0.2 * plain.side[0]
