"""The public API: load_model refusals, and reconstruct / reconstruct_all on real photos.

The weights are a small LAPModel at its seeded initialisation, saved and loaded through the real
weights format: these tests check the pipeline (shapes, ranges, conventions, crops, progress,
cancel, refinement), not the quality of a trained model.
"""

import json
import struct
import threading

import numpy as np
import pytest
import torch
from matplotlib import cbook
from safetensors.torch import save_file
from skimage import data

import lap_model
from lap_model.config import ModelConfig, NetworkConfig, to_dict
from lap_model.errors import CancelledError, ConfigError, NoFaceError, WeightsError
from lap_model.model import LAPModel
from lap_model.reconstruct import load_model, prepare_photo, reconstruct, reconstruct_all
from lap_model.weights import register_model, save_model_file

SMALL = ModelConfig(network=NetworkConfig(nf=8, zdim=16, agg_channels=16, target_sizes=(64, 128)))
ASTRONAUT_EYES = ((205, 102), (248, 103))


@pytest.fixture(scope="module")
def weights_file(tmp_path_factory):
    torch.manual_seed(0)
    path = tmp_path_factory.mktemp("weights") / "small.safetensors"
    save_model_file(path, LAPModel(SMALL).state_dict(), to_dict(SMALL), {"note": "seeded init"}, "test-small")
    return path


@pytest.fixture(scope="module")
def model(weights_file):
    return load_model(weights_file)


@pytest.fixture(scope="module")
def hopper():
    return cbook.get_sample_data("grace_hopper.jpg", asfileobj=False)


@pytest.fixture(scope="module")
def astronaut_rec(model):
    return reconstruct(data.astronaut(), resolution=128, model=model)


# ---- load_model -------------------------------------------------------------------------------


def test_load_model_reports_id_and_version(model, weights_file):
    assert model.model_id == "test-small" and model.version.startswith(f"{lap_model.__version__}+")
    assert model.config == SMALL and not model.model.training and model.path == str(weights_file)


def test_a_tampered_tensor_is_refused(weights_file, tmp_path):
    raw = bytearray(weights_file.read_bytes())
    raw[-3] ^= 0xFF  # flip bits inside the last tensor's data
    bad = tmp_path / "tampered.safetensors"
    bad.write_bytes(bytes(raw))
    with pytest.raises(WeightsError, match=r"tampered\.safetensors: its tensors do not match"):
        load_model(bad)


def test_another_format_version_is_refused(tmp_path):
    path = tmp_path / "future.safetensors"
    save_file({"w": torch.zeros(2)}, str(path), metadata={"format_version": "99"})
    with pytest.raises(WeightsError, match=r"future\.safetensors: weights format_version 99"):
        load_model(path)


@pytest.mark.parametrize("content", [b"", b"not weights at all", struct.pack("<Q", 10**9) + b"{}"])
def test_a_file_that_is_not_weights_is_refused(tmp_path, content):
    path = tmp_path / "junk.safetensors"
    path.write_bytes(content)
    with pytest.raises(WeightsError, match=r"junk\.safetensors: not a safetensors file"):
        load_model(path)


def test_missing_and_mismatched_files_are_refused(tmp_path, weights_file):
    with pytest.raises(WeightsError, match="nowhere.safetensors: weights file not found"):
        load_model(tmp_path / "nowhere.safetensors")
    other = ModelConfig(network=NetworkConfig(nf=12, zdim=16, agg_channels=16, target_sizes=(64,)))
    wrong = tmp_path / "wrong.safetensors"
    save_model_file(wrong, LAPModel(SMALL).state_dict(), to_dict(other), {}, "wrong")
    with pytest.raises(WeightsError, match=r"wrong\.safetensors: the tensors do not fit"):
        load_model(wrong)


def test_default_weights_are_checked_against_the_registry(monkeypatch, tmp_path, weights_file):
    import lap_model.weights as weights

    registry = tmp_path / "registry.json"
    monkeypatch.setattr(weights, "REGISTRY_PATH", registry)
    monkeypatch.setattr(weights, "DEFAULT_WEIGHTS_PATH", tmp_path / "absent.safetensors")
    with pytest.raises(WeightsError, match="absent.safetensors: the shipped weights are not installed"):
        load_model()
    monkeypatch.setattr(weights, "DEFAULT_MODEL_ID", "test-small")
    register_model("test-small", weights_file, "test", registry_path=registry)
    assert load_model().model_id == "test-small"
    entry = json.loads(registry.read_text())
    entry["test-small"]["sha256"] = "0" * 64
    registry.write_text(json.dumps(entry))
    with pytest.raises(WeightsError, match=r"sha256 is [0-9a-f]{64}, expected 0{64}"):
        load_model()


# ---- reconstruct --------------------------------------------------------------------------------


def test_every_field_has_its_shape_and_range(astronaut_rec):
    r = astronaut_rec
    assert r.resolution == 128 and r.target_index == 0 and r.model_id == "test-small"
    assert r.canonical_depth.shape == (64, 64) and r.canonical_albedo.shape == (64, 64, 3)
    for name in ("depth", "confidence", "depth_view", "shading"):
        assert getattr(r, name).shape == (128, 128) and getattr(r, name).dtype == np.float32, name
    for name in ("albedo", "normal", "rerender", "image"):
        assert getattr(r, name).shape == (128, 128, 3) and getattr(r, name).dtype == np.float32, name
    for name in ("albedo", "rerender", "image", "canonical_albedo"):
        assert 0 <= getattr(r, name).min() and getattr(r, name).max() <= 1, name
    assert 0.9 <= r.depth.min() and r.depth.max() <= 1.1  # RendererConfig min/max depth
    assert np.allclose(np.linalg.norm(r.normal, axis=-1), 1, atol=1e-3)
    assert (r.confidence > 0).all()
    assert r.mask_view.dtype == bool and r.mask_view.mean() > 0.5
    # depth_view is NaN off the face: the face prior warped into the view, within the rendered mask
    assert r.face_mask.shape == (128, 128) and r.face_mask.dtype == bool and 0.3 < r.face_mask.mean() < 0.8
    assert r.face_mask_view.shape == (128, 128) and not (r.face_mask_view & ~r.mask_view).any()
    assert np.array_equal(np.isnan(r.depth_view), ~r.face_mask_view)
    assert r.photo_weights.shape == (1,) and r.photo_weights.sum() == pytest.approx(1, abs=1e-5)
    assert r.fov_deg == 10.0 and r.rot_center_depth == 1.0


def test_light_and_view_follow_the_results_conventions(astronaut_rec):
    light, view = astronaut_rec.light, astronaut_rec.view
    assert 0 <= light.ambient <= 1 and 0 <= light.diffuse <= 1
    assert np.linalg.norm(light.direction) == pytest.approx(1, abs=1e-5)
    assert light.direction[2] < 0  # towards the light, which is on the camera's side of the face
    assert all(abs(a) <= 60 for a in view.rotation_deg)  # xyz_rotation_range_deg
    assert all(abs(t) <= 0.1 for t in view.translation[:2]) and view.translation[2] == 0


def test_crop_of_the_astronaut_holds_her_face(astronaut_rec):
    crop = astronaut_rec.crops[0]
    x0, y0, x1, y1 = crop.box
    assert crop.path == "<array 0>" and crop.detected and crop.original_size == (512, 512)
    assert all(x0 < x < x1 and y0 < y < y1 for x, y in ASTRONAUT_EYES)
    matrix = crop.crop_to_original
    corner = matrix @ np.array([127.5, 127.5, 1.0])
    assert np.allclose(corner[:2] + 0.5, (x1, y1))  # the matrix is at the result's resolution


def test_a_collection_is_aggregated_once_and_each_photo_targeted(model, hopper):
    photos = [data.astronaut(), hopper]
    recs = reconstruct_all(photos, resolution=64, model=model)
    assert [r.target_index for r in recs] == [0, 1]
    assert np.allclose(recs[0].canonical_depth, recs[1].canonical_depth)
    assert np.allclose(recs[0].photo_weights, recs[1].photo_weights) and recs[0].photo_weights.shape == (2,)
    assert recs[1].crops[1].path == hopper and recs[1].image.shape == (64, 64, 3)
    # Target-specific (the seeded refiners start as an identity residual, so d_t = d_c here).
    assert recs[0].view != recs[1].view and not np.allclose(recs[0].image, recs[1].image)
    assert not np.allclose(recs[0].rerender, recs[1].rerender)
    single = reconstruct(photos, target=1, resolution=64, model=model)
    assert np.allclose(single.depth, recs[1].depth, atol=1e-5)


def test_no_detect_and_prepared_photos(model, hopper):
    prepared = prepare_photo(hopper, 64, detect=False)
    assert prepared.info.box == (0, 44, 512, 556)
    rec = reconstruct(prepared, resolution=64, model=model)
    assert np.array_equal(rec.image, prepared.crop) and not rec.crops[0].detected


def test_progress_reaches_one_and_cancel_stops(model):
    seen = []
    reconstruct(data.astronaut(), resolution=64, model=model, progress=lambda f, m: seen.append((f, m)))
    fractions = [f for f, _ in seen]
    assert fractions == sorted(fractions) and fractions[-1] == 1.0 and seen[-1][1] == "done"
    cancel = threading.Event()

    def cancel_on_first_report(fraction, message):
        cancel.set()

    with pytest.raises(CancelledError):
        reconstruct(
            data.astronaut(), model=model, resolution=64, progress=cancel_on_first_report, cancel=cancel
        )


def test_stage_timings_fill_the_callers_dict_and_the_results(model):
    timings = {}
    recs = reconstruct_all([data.astronaut(), data.astronaut()], resolution=64, model=model, timings=timings)
    assert set(timings) == {"load model", "load photos", "detect", "model"}
    assert all(timings[k] > 0 for k in ("load photos", "detect", "model"))
    assert all(r.timings == timings for r in recs)
    # a failed call keeps what ran before the error
    spent = {}
    blank = np.zeros((80, 80, 3), np.uint8)  # no face in it
    with pytest.raises(NoFaceError):
        reconstruct([data.astronaut(), blank], resolution=64, model=model, timings=spent)
    assert spent["detect"] > 0 and "model" not in spent


def test_refinement_fine_tunes_a_copy(model):
    before = [p.detach().clone() for p in model.model.parameters()]
    messages = []
    plain = reconstruct(data.astronaut(), resolution=64, model=model)
    refined = reconstruct(
        data.astronaut(), resolution=64, model=model, refine_steps=2, progress=lambda f, m: messages.append(m)
    )
    assert sum("refining" in m for m in messages) == 2
    assert refined.model_version.endswith("+refined2")
    assert not np.allclose(plain.depth, refined.depth)
    assert all(torch.equal(a, b) for a, b in zip(before, model.model.parameters(), strict=True))


def test_bad_requests_are_refused(model):
    with pytest.raises(ConfigError, match="resolution 100 is not supported"):
        reconstruct(data.astronaut(), resolution=100, model=model)
    with pytest.raises(ConfigError, match="target 3 is not a photo index; the collection has 1 photo"):
        reconstruct(data.astronaut(), target=3, resolution=64, model=model)
    with pytest.raises(ConfigError, match="target 2 is not a photo index"):  # checked before any loading
        reconstruct(["/nowhere/a.jpg", "/nowhere/b.jpg"], target=2, resolution=64, model=model)
    with pytest.raises(ConfigError, match="no photos given"):
        reconstruct([], model=model)
    wall = np.tile(np.linspace(0, 1, 200, dtype=np.float32), (200, 1))
    with pytest.raises(NoFaceError, match=r"^<array 1>: no face found"):
        reconstruct([data.astronaut(), np.dstack([wall] * 3)], resolution=64, model=model)


def test_synthetic_collection_lines_up_with_its_ground_truth(model):
    synthetic = pytest.importorskip("lap_model.data.synthetic")
    from lap_model.config import SyntheticConfig
    from lap_model.metrics import evaluation_mask, mad, side

    faces = synthetic.SyntheticFaces(SyntheticConfig(image_size=64), seed=0)
    collection = faces.render_collection(faces.heldout_index(1), 3, difficulty=0.3)
    recs = reconstruct_all(list(collection.images), resolution=64, detect=False, model=model)
    for rec, image, gt in zip(recs, collection.images, collection.depth_view, strict=True):
        assert np.allclose(rec.image, image, atol=1e-6)  # already framed: the crop is the render
        assert rec.crops[rec.target_index].box == (0, 0, 64, 64)
        gt_mask = np.isfinite(gt)
        assert (rec.mask_view & gt_mask).sum() > 0.9 * gt_mask.sum()  # the model's view covers the face
        face = np.isfinite(rec.depth_view)  # the face region in the view (NaN elsewhere)
        pred = torch.from_numpy(np.where(face, rec.depth_view, 1.0))[None]
        mask = evaluation_mask(torch.from_numpy(gt)[None], torch.from_numpy(face)[None])
        error = side(pred, torch.from_numpy(gt)[None], mask)
        angle = mad(pred, torch.from_numpy(gt)[None], mask, rec.fov_deg)
        assert torch.isfinite(error).all() and 0 <= float(angle) <= 180


def test_unusable_devices_are_refused_before_loading(weights_file):
    with pytest.raises(ConfigError, match="'banana' is not a torch device"):
        load_model(weights_file, device="banana")
    if not torch.cuda.is_available():
        with pytest.raises(ConfigError, match="no CUDA GPU is available"):
            load_model(weights_file, device="cuda")


def test_a_given_model_runs_where_it_is_and_is_not_moved(model):
    before = [p.device for p in model.model.parameters()]
    rec = reconstruct(data.astronaut(), resolution=64, model=model, device="cuda", texture="model")
    assert rec.depth.shape == (64, 64) and [p.device for p in model.model.parameters()] == before


def test_the_public_stages_compose_to_reconstruct(model):
    # prepare -> predict -> fit -> texture -> convert, called one by one, is reconstruct itself
    from lap_model.inference.stages import fit_config
    from lap_model.phototexture import TextureOptions
    from lap_model.reconstruct import ReconstructOptions, convert, fit, predict, prepare, texture

    photos = [data.astronaut()] * 3
    whole = reconstruct(photos, target=1, resolution=64, model=model, texture_size=64)
    collection = prepare(photos, model, ReconstructOptions(resolution=64))
    out = predict(model, collection.tensor, 1, 64, collection.prior)
    out, error = fit(model, out, collection.tensor, fit_config(True))
    textured = texture(out, collection.photos, 1, 64, model, TextureOptions(size=64))
    staged = convert(out, collection.photos, 1, 64, model, textured, collection.landmark_prior, error)
    assert staged.fit_error == whole.fit_error and staged.fit_error is not None  # 3 photos: the fit ran
    for name in ("depth", "depth_view", "albedo", "texture", "photo_weights"):
        assert np.array_equal(getattr(staged, name), getattr(whole, name), equal_nan=True), name
    assert np.array_equal(staged.face_mask_view, whole.face_mask_view)
    assert staged.views == whole.views and staged.lights == whole.lights
