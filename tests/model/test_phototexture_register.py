"""Registering a photo to a finished asset (lap_model.phototexture.register)."""

import dataclasses

import numpy as np
import pytest
import torch

from lap_model.data.synthetic import SyntheticFaces
from lap_model.errors import ConfigError
from lap_model.phototexture.register import REGISTER_STEPS
from lap_model.reconstruct import Registration, load_model, reconstruct, register_photo, render_registered
from lap_model.results import Light, View

torch.set_num_threads(1)


@pytest.fixture(scope="module")
def left_out():
    """A held-out synthetic collection of four photos, photo 0 left out of the texture, and its photos."""
    faces = SyntheticFaces()
    coll = faces.render_collection(faces.heldout_index(4), 4, 0.3, rng_or_seed=4)
    photos = [np.ascontiguousarray(im) for im in coll.images]
    rec = reconstruct(photos, target=1, resolution=64, detect=False, model=load_model(), texture_size=128,
                      texture_exclude=(0,))
    return rec, photos


def _moved(view: View) -> View:
    rotation = tuple(a + d for a, d in zip(view.rotation_deg, (2.0, -3.0, 1.5), strict=True))
    translation = (view.translation[0] + 0.01, view.translation[1] - 0.005, view.translation[2])
    return View(rotation, translation)


@pytest.mark.parametrize("steps", [120, REGISTER_STEPS])
def test_registration_recovers_a_known_view_light_and_tint(left_out, steps):
    rec, _ = left_out
    start_light = rec.lights[0]
    truth = Registration(_moved(rec.views[0]),
                         dataclasses.replace(start_light, ambient=min(1.0, start_light.ambient + 0.05)),
                         (1.1, 0.95, 1.0), 0.0, 0.0, 0)  # fmt: skip
    photo, _ = render_registered(rec, truth)
    found = register_photo(rec, photo, rec.views[0], start_light, steps=steps)
    angles = np.subtract(found.view.rotation_deg, truth.view.rotation_deg)
    # the canonical-frame comparison resamples the photo once more than the render made it: part of the
    # 3-degree offset stays at 64 px, whatever the steps, and how much depends on the asset (0.4-1.8 deg
    # over held-out identities 1-8 with this test's settings, research/register_spread.py; 0.74 on this one)
    assert np.abs(angles).max() < 1.0, angles
    assert np.abs(np.subtract(found.view.translation[:2], truth.view.translation[:2])).max() < 0.004
    tint = np.asarray(found.tint) / np.asarray(truth.tint)
    assert np.prod(found.tint) == pytest.approx(1.0, abs=1e-4)
    assert np.abs(tint / tint.mean() - 1).max() < 0.01, found.tint  # the brightness is the light's
    assert found.error_after < 0.05 * found.error_before, (found.error_before, found.error_after)
    assert found.steps == steps


def test_registering_the_left_out_photo_brings_the_render_closer_to_it(left_out):
    rec, photos = left_out
    # from the networks' view of it (the collection fit has already placed rec.views[0] against the face)
    networks = reconstruct(photos, target=1, resolution=64, detect=False, model=load_model(), texture="model",
                           collection_fit=False)  # fmt: skip
    found = register_photo(rec, photos[0], networks.views[0], networks.lights[0])
    assert found.error_after < 0.9 * found.error_before, (found.error_before, found.error_after)
    assert np.abs(np.subtract(found.view.rotation_deg, networks.views[0].rotation_deg)).max() < 10
    placed = register_photo(rec, photos[0], rec.views[0], rec.lights[0])
    assert placed.error_before < found.error_before  # the placed view starts closer
    image, covered = render_registered(rec, found)
    assert image.shape == (64, 64, 3) and covered.mean() > 0.5 and 0 <= image.min() and image.max() <= 1
    assert isinstance(found.light, Light) and abs(np.linalg.norm(found.light.direction) - 1) < 1e-5


def test_a_crop_of_the_wrong_size_is_a_clear_error(left_out):
    rec, photos = left_out
    with pytest.raises(ConfigError, match=r"prepare_photo at resolution 64"):
        register_photo(rec, np.zeros((128, 128, 3), np.float32))
