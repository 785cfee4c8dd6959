"""Tests of lap_model.weights: stamped safetensors save/load and the registry."""

from __future__ import annotations

import json
import pickle
import struct
from pathlib import Path

import pytest
import torch
from safetensors.torch import save_file

import lap_model
from lap_model import weights as W
from lap_model.errors import WeightsError


def _state_dict() -> dict[str, torch.Tensor]:
    g = torch.Generator().manual_seed(0)
    base = torch.randn(6, 4, generator=g)
    return {
        "enc.conv.weight": torch.randn(8, 3, 3, 3, generator=g),
        "enc.conv.bias": torch.randn(8, generator=g),
        "dec.scale": torch.tensor(0.5),  # 0-dim
        "bn.num_batches_tracked": torch.tensor(7, dtype=torch.int64),
        "half": torch.randn(5, generator=g).to(torch.float16),
        "bf16": torch.randn(3, 2, generator=g).to(torch.bfloat16),
        "view.t": base.t(),  # non-contiguous
        "view.row": base[1],  # shares storage with view.t
    }


CONFIG = {"network": {"nf": 16, "zdim": 128}, "renderer": {"fov_deg": 10.0}}
RECIPE = {"stages": [1, 2, 3], "seed": 0}


def _save(tmp_path: Path, name="m.safetensors", **kw) -> Path:
    path = tmp_path / name
    W.save_model_file(path, _state_dict(), CONFIG, RECIPE, model_id="test-model", **kw)
    return path


def _data_offset(path: Path) -> int:
    (n,) = struct.unpack("<Q", path.read_bytes()[:8])
    return 8 + n


def test_round_trip_exact_tensors_and_metadata(tmp_path):
    sd = _state_dict()
    path = tmp_path / "m.safetensors"
    digest = W.save_model_file(path, sd, CONFIG, RECIPE, model_id="test-model")
    assert digest == W.file_sha256(path) and len(digest) == 64
    loaded, meta = W.load_model_file(path, expected_sha256=digest)
    assert set(loaded) == set(sd)
    for k, t in sd.items():
        assert loaded[k].dtype == t.dtype and loaded[k].shape == t.shape, k
        assert torch.equal(loaded[k], t), k
    assert meta.format_version == W.FORMAT_VERSION == 1
    assert meta.package_version == lap_model.__version__
    assert meta.model_id == "test-model"
    assert meta.config == CONFIG and meta.recipe == RECIPE
    assert meta.file_sha256 == digest
    assert meta.tensors_sha256 == W.tensors_sha256(sd)
    assert meta.created.endswith("+00:00")
    assert not list(tmp_path.glob(".*.tmp")), "temporary file left behind"


def test_tensors_sha256_depends_on_name_dtype_shape_and_values():
    t = torch.arange(6, dtype=torch.float32)
    ref = W.tensors_sha256({"a": t})
    assert W.tensors_sha256({"a": t.clone()}) == ref
    assert W.tensors_sha256({"b": t}) != ref
    assert W.tensors_sha256({"a": t.to(torch.float64)}) != ref
    assert W.tensors_sha256({"a": t.reshape(2, 3)}) != ref
    u = t.clone()
    u[3] += 1
    assert W.tensors_sha256({"a": u}) != ref


def test_tampered_tensor_byte_is_refused(tmp_path):
    path = _save(tmp_path)
    data = bytearray(path.read_bytes())
    off = _data_offset(path)
    assert off < len(data)
    data[off + (len(data) - off) // 2] ^= 0x01
    path.write_bytes(bytes(data))
    with pytest.raises(WeightsError, match="tensors_sha256") as e:
        W.load_model_file(path)
    assert str(path) in str(e.value)


def test_expected_sha256_mismatch_is_refused(tmp_path):
    path = _save(tmp_path)
    with pytest.raises(WeightsError, match="expected") as e:
        W.load_model_file(path, expected_sha256="0" * 64)
    assert str(path) in str(e.value)


def test_truncated_file_is_refused(tmp_path):
    path = _save(tmp_path)
    data = path.read_bytes()
    path.write_bytes(data[: len(data) - 10])
    with pytest.raises(WeightsError, match="corrupt or truncated") as e:
        W.load_model_file(path)
    assert str(path) in str(e.value)
    path.write_bytes(data[:5])
    with pytest.raises(WeightsError, match="not a safetensors file"):
        W.load_model_file(path)


class _Trap:
    """Unpickling this touches a file: proof that a loader unpickled."""

    def __init__(self, sentinel: Path):
        self.sentinel = sentinel

    def __reduce__(self):
        return (Path.touch, (self.sentinel,))


@pytest.mark.parametrize("writer", ["pickle", "torch.save"])
def test_pickle_renamed_safetensors_is_refused_without_unpickling(tmp_path, writer):
    sentinel = tmp_path / "unpickled"
    path = tmp_path / "evil.safetensors"
    payload = {"w": torch.zeros(3), "trap": _Trap(sentinel)}
    if writer == "pickle":
        path.write_bytes(pickle.dumps(payload))
    else:
        torch.save(payload, path)
    with pytest.raises(WeightsError, match="not a safetensors file") as e:
        W.load_model_file(path)
    assert str(path) in str(e.value)
    assert not sentinel.exists()


def test_missing_file_is_refused(tmp_path):
    with pytest.raises(WeightsError, match="not found") as e:
        W.load_model_file(tmp_path / "nope.safetensors")
    assert "nope.safetensors" in str(e.value)


def test_wrong_or_missing_format_version_is_refused(tmp_path):
    sd = {"w": torch.ones(2)}
    stamp = W.tensors_sha256(sd)
    base = {
        "package_version": "0.1.0",
        "model_id": "x",
        "config": "{}",
        "recipe": "{}",
        "tensors_sha256": stamp,
    }
    wrong = tmp_path / "v2.safetensors"
    save_file(sd, str(wrong), metadata={**base, "format_version": "2"})
    with pytest.raises(WeightsError, match="format_version 2") as e:
        W.load_model_file(wrong)
    assert str(wrong) in str(e.value)
    plain = tmp_path / "plain.safetensors"
    save_file(sd, str(plain))
    with pytest.raises(WeightsError, match="no format_version"):
        W.load_model_file(plain)
    # The right version loads: the refusals above are about the version only.
    ok = tmp_path / "v1.safetensors"
    save_file(sd, str(ok), metadata={**base, "format_version": "1"})
    loaded, meta = W.load_model_file(ok)
    assert torch.equal(loaded["w"], sd["w"]) and meta.format_version == 1


def test_no_overwrite_without_flag(tmp_path):
    path = _save(tmp_path)
    before = path.read_bytes()
    with pytest.raises(WeightsError, match="overwrite=True") as e:
        W.save_model_file(path, {"w": torch.zeros(1)}, CONFIG)
    assert str(path) in str(e.value)
    assert path.read_bytes() == before
    W.save_model_file(path, {"w": torch.zeros(1)}, CONFIG, overwrite=True)
    loaded, _ = W.load_model_file(path)
    assert set(loaded) == {"w"}


def test_unserialisable_config_is_refused(tmp_path):
    path = tmp_path / "m.safetensors"
    with pytest.raises(WeightsError, match="config is not JSON-serialisable"):
        W.save_model_file(path, {"w": torch.zeros(1)}, {"bad": object()})
    assert not path.exists()


def test_register_and_look_up(tmp_path):
    registry = tmp_path / "registry.json"
    path = _save(tmp_path)
    entry = W.register_model("test-model", path, "a test model", registry_path=registry)
    assert entry.file == "m.safetensors" and entry.path == path
    assert entry.sha256 == W.file_sha256(path) and entry.description == "a test model"
    on_disk = json.loads(registry.read_text())
    assert on_disk == {
        "test-model": {"file": "m.safetensors", "sha256": entry.sha256, "description": "a test model"}
    }
    assert W.registry_entry("test-model", registry) == entry
    loaded, meta = W.load_registered("test-model", registry)
    assert meta.file_sha256 == entry.sha256 and torch.equal(
        loaded["enc.conv.bias"], _state_dict()["enc.conv.bias"]
    )
    with pytest.raises(WeightsError, match="known: test-model"):
        W.registry_entry("other", registry)
    with pytest.raises(WeightsError, match="stamped model_id"):
        W.register_model("other", path, "wrong id", registry_path=registry)
    # Replacing the file behind the registry's back is caught by the whole-file sha256.
    W.save_model_file(path, {"w": torch.zeros(1)}, CONFIG, model_id="test-model", overwrite=True)
    with pytest.raises(WeightsError, match="expected"):
        W.load_registered("test-model", registry)


def test_paths():
    assert W.WEIGHTS_DIR == Path(lap_model.__file__).parent / "weights"
    assert W.DEFAULT_WEIGHTS_PATH == W.WEIGHTS_DIR / "lap_default.safetensors"
    assert W.REGISTRY_PATH == W.WEIGHTS_DIR / "registry.json"


def test_registered_ids_lists_the_registry_and_nothing_without_one(tmp_path):
    from lap_model.weights import registered_ids

    assert {"lap-default", "lap-noprior", "lap-prior-0.2.0"} <= set(registered_ids())
    assert registered_ids(tmp_path / "registry.json") == []


def test_every_shipped_file_loads_with_its_retired_options_dropped():
    from lap_model.config import RETIRED_OPTIONS, model_config_from_stored
    from lap_model.reconstruct import load_model

    carried = set()
    for model_id in W.registered_ids():
        entry = W.registry_entry(model_id)
        _, meta = W.load_model_file(entry.path, expected_sha256=entry.sha256)  # the files are untouched
        for section, retired in RETIRED_OPTIONS.items():
            for key, off in retired.items():
                if key in meta.config.get(section, {}):
                    assert meta.config[section][key] == off, (model_id, key)
                    carried.add(key)
        config = model_config_from_stored(meta.config)
        assert not hasattr(config.loss, "perceptual") and not hasattr(config.landmark_prior, "target_guide")
        assert load_model(entry.path).model_id == meta.model_id
    assert carried == {key for retired in RETIRED_OPTIONS.values() for key in retired}


@pytest.mark.parametrize(
    "section, key, value",
    [
        ("landmark_prior", "target_guide", True),
        ("loss", "perceptual", "vgg16"),
        ("loss", "vgg16_path", "vgg16.safetensors"),
        ("loss", "set_view_depth_supervision", 10.0),
        ("loss", "set_view_normal_supervision", 100.0),
    ],
)
def test_a_stored_config_with_a_retired_option_switched_on_is_refused_by_name(tmp_path, section, key, value):
    from lap_model.config import model_config_from_stored
    from lap_model.errors import ConfigError
    from lap_model.reconstruct import load_model

    state, meta = W.load_registered("lap-default")
    stored = json.loads(json.dumps(meta.config))
    stored[section][key] = value
    with pytest.raises(ConfigError, match=rf"{section}\.{key} = {value!r}.*no longer has"):
        model_config_from_stored(stored)
    path = tmp_path / "old.safetensors"
    W.save_model_file(path, state, stored, meta.recipe, model_id="old-model")
    with pytest.raises(WeightsError, match=rf"old\.safetensors: .*{section}\.{key} = "):
        load_model(path)


def test_the_loaded_model_is_channels_last_and_computes_what_the_plain_layout_does():
    """load_model keeps the convolutions channels-last (faster on a CPU); the outputs are the plain
    layout's to float rounding."""
    import copy

    import numpy as np

    from lap_model.data.synthetic import SyntheticFaces
    from lap_model.inference.loading import load_model

    loaded = load_model().model
    conv = next(m for m in loaded.modules() if isinstance(m, torch.nn.Conv2d))
    assert conv.weight.is_contiguous(memory_format=torch.channels_last)
    plain = copy.deepcopy(loaded).to(memory_format=torch.contiguous_format)
    faces = SyntheticFaces()
    coll = faces.render_collection(faces.heldout_index(3), 3, 0.6, rng_or_seed=3)
    photos = torch.from_numpy(np.stack(coll.images)).permute(0, 3, 1, 2)[None].float() * 2 - 1
    with torch.inference_mode():
        a, b = (net(photos, resolution=128, render_set=False, render_flip=False) for net in (loaded, plain))
    for name in ("target_depth", "target_albedo", "view", "light", "canon_depth"):
        assert torch.allclose(getattr(a, name), getattr(b, name), atol=1e-5), name
