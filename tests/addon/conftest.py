"""Fixtures for the Blender add-on tests (headless, the bpy module).

BLENDER_USER_RESOURCES points at a temporary folder *before* bpy is imported, so the tests never
touch ~/.config/blender.  Every test starts from an empty file (read_homefile(use_empty=True), which
keeps the enabled add-ons).  The weights are the shipped ones when installed; otherwise a
randomly initialised model saved with lap_model.weights (the tests then check the add-on's plumbing,
not the quality of the face).
"""

from __future__ import annotations

import os
import sys
import tempfile
from pathlib import Path

_USER = tempfile.mkdtemp(prefix="lap_blender_user_")
os.environ["BLENDER_USER_RESOURCES"] = _USER
os.environ.setdefault("OMP_NUM_THREADS", "1")

ROOT = Path(__file__).resolve().parents[2]
HERE = Path(__file__).resolve().parent
# tests/model holds the corpus of odd photo files (bad_inputs), which the batch tests share
for p in (str(ROOT), str(HERE), str(HERE.parent / "model")):
    if p not in sys.path:
        sys.path.insert(0, p)

import bpy  # noqa: E402, I001  (bpy first: it puts addon_utils on sys.path)
import addon_utils  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402

ADDON = "lap_blender_addon"


@pytest.fixture(scope="session")
def addon():
    """The add-on, enabled the way Blender enables it (so its preferences exist)."""
    mod = addon_utils.enable(ADDON, default_set=True, handle_error=None)
    assert mod is not None, "the add-on failed to enable"
    yield mod
    addon_utils.disable(ADDON, default_set=True)


@pytest.fixture(scope="session")
def weights_path(tmp_path_factory):
    """None when the shipped weights load; else a random-init weights file (same format, same code path)."""
    from lap_model.errors import WeightsError
    from lap_model.reconstruct import load_model

    try:
        load_model()
        return None
    except WeightsError:
        pass
    import torch

    from lap_model.config import ModelConfig, to_dict
    from lap_model.model import LAPModel
    from lap_model.weights import save_model_file

    torch.manual_seed(0)
    cfg = ModelConfig()
    path = tmp_path_factory.mktemp("weights") / "random_init.safetensors"
    save_model_file(
        path,
        LAPModel(cfg).state_dict(),
        to_dict(cfg),
        recipe={"kind": "random init for tests"},
        model_id="random-init-test",
    )
    return str(path)


@pytest.fixture(autouse=True)
def clean_file(request):
    """An empty file for every test; no LAP job left over."""
    bpy.ops.wm.read_homefile(use_empty=True)
    from lap_blender_addon import jobs

    jobs.reset()
    yield


@pytest.fixture
def prefs(addon, weights_path):
    """The add-on preferences pointed at the test weights."""
    p = bpy.context.preferences.addons[ADDON].preferences
    old = p.weights_path
    p.weights_path = weights_path or ""
    yield p
    p.weights_path = old


@pytest.fixture(scope="session")
def astronaut_png(tmp_path_factory) -> str:
    """A real photo: scikit-image's astronaut (Eileen Collins, NASA, public domain)."""
    import cv2
    from skimage import data

    path = tmp_path_factory.mktemp("photos") / "astronaut.png"
    cv2.imwrite(str(path), np.ascontiguousarray(data.astronaut()[..., ::-1]))
    return str(path)


@pytest.fixture(scope="session")
def computed(addon, weights_path, astronaut_png):
    """One real reconstruction of the astronaut at 128 px (model run once per session)."""
    from lap_blender_addon import api

    return api.compute(api.request_of((astronaut_png,), resolution=128, weights_path=weights_path))
