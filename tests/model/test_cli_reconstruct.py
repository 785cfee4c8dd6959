"""lap-reconstruct end to end: the asset folder, the bad-input corpus, overwrite refusal, exit codes.

Most runs call ``reconstruct_main`` in-process (a subprocess pays ~3 s of imports); one runs
``python -m lap_model.cli reconstruct`` for real to check what a user's terminal shows.
"""

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest
import torch
from bad_inputs.corpus import CASES, SPECIAL_FILES, make_corpus, make_special_files
from PIL import Image

from lap_model.cli import main, reconstruct_main
from lap_model.config import ModelConfig, NetworkConfig, to_dict
from lap_model.export import ASSET_FILES, asset_folder_names, encode_normal_map
from lap_model.model import LAPModel
from lap_model.weights import save_model_file

REPO = Path(__file__).resolve().parents[2]
SMALL = ModelConfig(network=NetworkConfig(nf=8, zdim=16, agg_channels=16, target_sizes=(64, 128)))


@pytest.fixture(scope="module")
def weights(tmp_path_factory):
    torch.manual_seed(0)
    path = tmp_path_factory.mktemp("weights") / "small.safetensors"
    save_model_file(path, LAPModel(SMALL).state_dict(), to_dict(SMALL), {"note": "seeded init"}, "test-small")
    return str(path)


@pytest.fixture(scope="module")
def corpus(tmp_path_factory):
    return make_corpus(tmp_path_factory.mktemp("corpus"))


@pytest.fixture(scope="module")
def astronaut_file(corpus):
    return corpus["cmyk.jpg"].parent / "astronaut.png"


@pytest.fixture(scope="module", autouse=True)
def _astronaut_png(astronaut_file):
    from skimage import data

    Image.fromarray(data.astronaut()).save(astronaut_file)


def test_asset_folder_holds_every_file_readable(weights, astronaut_file, tmp_path, capsys):
    out = tmp_path / "out"
    rc = reconstruct_main([str(astronaut_file), "--output", str(out), "--weights", weights, "-r", "128"])
    assert rc == 0
    folder = out / "astronaut"
    assert sorted(p.name for p in folder.iterdir()) == sorted(ASSET_FILES)
    params = json.loads((folder / "params.json").read_text())
    assert params["resolution"] == 128 and params["model_id"] == "test-small"
    assert params["aggregation_weight"] == pytest.approx(1.0)
    box = params["crop_box"]
    assert box["x1"] - box["x0"] == box["y1"] - box["y0"] and box["x0"] < 205 < 248 < box["x1"]
    assert len(params["light"]["direction"]) == 3 and len(params["view"]["rotation_deg"]) == 3
    albedo = cv2.imread(str(folder / "albedo.png"))
    assert albedo.shape == (512, 512, 3)  # the photo texture, 512 px by default
    depth16 = cv2.imread(str(folder / "depth.png"), cv2.IMREAD_UNCHANGED)
    assert depth16.dtype == np.uint16 and depth16.shape == (128, 128) and depth16.max() == 65535
    lo, hi = params["depth_png"]["min"], params["depth_png"]["max"]
    assert 0.9 <= lo < hi <= 1.1
    depth_view = np.load(folder / "depth_view.npy")
    assert depth_view.dtype == np.float32 and depth_view.shape == (128, 128) and np.isnan(depth_view).any()
    assert np.load(folder / "depth_canonical.npy").shape == (64, 64)
    normal = cv2.imread(str(folder / "normal.png"))[..., ::-1]
    decoded = normal / 255.0 * 2 - 1
    assert np.allclose(np.linalg.norm(decoded, axis=-1), 1, atol=0.02)
    # Normals face out of the plane (blue > 0.5); an untrained depth has a few walls at ~90 degrees.
    assert (decoded[..., 2] > -0.02).all() and np.median(decoded[..., 2]) > 0.3
    mtl = (folder / "mesh.mtl").read_text()
    assert "map_Kd albedo.png" in mtl
    trimesh = pytest.importorskip("trimesh")
    mesh = trimesh.load(folder / "mesh.obj", process=False, force="mesh")
    # the mesh is cut along the face oval (lap_model.mesh.face_mesh): about the face prior's pixels
    from lap_model.inference.face_region import canonical_face_mask

    prior = int(canonical_face_mask(128).sum())
    assert 0.85 * prior < len(mesh.vertices) < 1.25 * prior and len(mesh.faces) > 0.9 * 2 * len(mesh.vertices)
    width = mesh.vertices[:, 0].max() - mesh.vertices[:, 0].min()
    assert 0.16 < width < 0.26  # the face (prior-masked) is about face_width = 0.2 across
    assert "astronaut.png -> " in capsys.readouterr().out


def test_normal_map_convention_is_opengl_y_up():
    up_and_out = np.array([[[0.0, -0.6, -0.8]]])  # camera space: up is -y, out of the face is -z
    r, g, b = encode_normal_map(up_and_out)[0, 0]
    assert r == 128 and g > 200 and b > 220


def test_texture_options_reach_the_asset(weights, astronaut_file, tmp_path):
    out = tmp_path / "out"
    args = [str(astronaut_file), "--weights", weights, "-q", "--texture-size", "256"]
    assert reconstruct_main([*args, "--output", str(out / "a"), "--texture-denoise", "0"]) == 0
    assert reconstruct_main([*args, "--output", str(out / "b")]) == 0
    grainy, default = (cv2.imread(str(out / f / "astronaut" / "albedo.png")) for f in ("a", "b"))
    assert grainy.shape == default.shape == (256, 256, 3)
    assert 0 < np.abs(grainy.astype(int) - default).mean() < 5  # the default filters a little grain
    assert reconstruct_main([*args, "--output", str(out / "c"), "--texture", "model"]) == 0
    from lap_model.reconstruct import load_model, reconstruct

    network = reconstruct(str(astronaut_file), model=load_model(weights), texture="model", texture_size=256)
    written = cv2.imread(str(out / "c" / "astronaut" / "albedo.png"))[..., ::-1].astype(int)
    assert np.abs(written - np.round(np.clip(network.texture, 0, 1) * 255)).max() <= 1  # the network's
    assert np.abs(written - default[..., ::-1]).mean() > 1  # not the photos'


def test_bad_inputs_get_one_line_each_and_the_rest_is_written(weights, corpus, tmp_path, capsys):
    out = tmp_path / "out"
    photos = [str(corpus[name]) for name in CASES]
    rc = reconstruct_main(photos + ["--output", str(out), "--weights", weights, "-r", "64", "-q"])
    captured = capsys.readouterr()
    assert rc == 1
    errors = [line for line in captured.err.splitlines() if line.startswith("error: ")]
    for name, phrase in CASES.items():
        folder = out / Path(name).stem
        if phrase is None:
            assert (folder / "mesh.obj").is_file(), f"{name} was not reconstructed"
        else:
            assert not folder.exists()
            assert any(str(corpus[name]) in e and phrase in e for e in errors), name
    assert len(errors) == sum(p is not None for p in CASES.values())
    assert "Traceback" not in captured.err
    # the closing summary lists every skipped photo again, with its reason
    summary = captured.err.split(f"skipped {len(errors)} of {len(CASES)} photo(s):\n")[1].splitlines()
    assert sorted(summary) == sorted(f"  {e.removeprefix('error: ')}" for e in errors)


def test_special_files_are_refused_before_the_model_loads(weights, astronaut_file, tmp_path):
    """A FIFO, a socket, /dev/zero and a symbolic link loop beside a good photo: a FIFO once blocked
    lap-reconstruct forever; each is refused by its stat before anything is loaded."""
    special = make_special_files(tmp_path / "special")
    env = dict(os.environ, PYTHONPATH=str(REPO), OMP_NUM_THREADS="1")
    command = [sys.executable, "-m", "lap_model.cli", "reconstruct", str(astronaut_file),
               *map(str, special.values()), "--output", str(tmp_path / "out"), "--weights", weights,
               "--resolution", "64"]  # fmt: skip
    done = subprocess.run(command, capture_output=True, text=True, env=env, timeout=120)
    assert done.returncode == 1
    first = done.stderr.splitlines()[: len(special)]  # refused before the progress bar or MediaPipe
    for line, (name, phrase) in zip(first, SPECIAL_FILES.items(), strict=True):
        assert line.startswith(f"error: {special[name]}: ") and phrase in line, line
    assert "skipped 4 of 5 photo(s):" in done.stderr and "Traceback" not in done.stderr
    assert (tmp_path / "out" / "astronaut" / "mesh.obj").is_file()
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == ["astronaut"]


def test_existing_files_are_never_overwritten_silently(weights, astronaut_file, tmp_path, capsys):
    out = tmp_path / "out"
    args = [str(astronaut_file), "--output", str(out), "--weights", weights, "-r", "64", "-q"]
    assert reconstruct_main(args) == 0
    obj = out / "astronaut" / "mesh.obj"
    obj.write_text("mine")
    capsys.readouterr()
    assert reconstruct_main(args) == 1
    err = capsys.readouterr().err
    assert f"error: {out / 'astronaut' / 'mesh.obj'}: already exists" in err
    assert obj.read_text() == "mine"
    assert reconstruct_main(args + ["--overwrite"]) == 0
    assert obj.read_text().startswith("# LAP Face mesh")


def test_same_stem_gets_distinct_folders(weights, astronaut_file, tmp_path):
    other = tmp_path / "b" / "astronaut.png"
    other.parent.mkdir()
    shutil.copy(astronaut_file, other)
    out = tmp_path / "out"
    args = [str(astronaut_file), str(other), "--output", str(out), "--weights", weights, "-r", "64", "-q"]
    assert reconstruct_main(args) == 0
    assert sorted(p.name for p in out.iterdir()) == ["astronaut", "astronaut-2"]
    weights_seen = [json.loads((out / n / "params.json").read_text())["aggregation_weights"] for n in
                    ("astronaut", "astronaut-2")]  # fmt: skip
    assert len(weights_seen[0]) == 2 and weights_seen[0] == weights_seen[1]
    assert asset_folder_names(["a.jpg", "x/a.png", "a-2.jpg", "a.tif"]) == ["a", "a-2", "a-2-2", "a-3"]


def test_bad_weights_and_options_fail_in_one_line(astronaut_file, tmp_path, capsys):
    junk = tmp_path / "junk.safetensors"
    junk.write_text("nope")
    out = str(tmp_path / "out")
    assert reconstruct_main([str(astronaut_file), "--output", out, "--weights", str(junk), "-q"]) == 2
    assert (
        capsys.readouterr().err.strip().splitlines()[-1].startswith(f"error: {junk}: not a safetensors file")
    )
    assert reconstruct_main([str(astronaut_file), "--output", out, "--refine-steps", "-1", "-q"]) == 2
    assert "--refine-steps must be 0 or more" in capsys.readouterr().err
    for flag, value in (("--texture-denoise", "9"), ("--texture-denoise", "nan"), ("--texture-size", "8")):
        assert reconstruct_main([str(astronaut_file), "--output", out, flag, value, "-q"]) == 2
        assert capsys.readouterr().err.strip().splitlines()[-1].startswith(f"error: {flag} must be")
    assert not (tmp_path / "out").exists()  # nothing was written
    with pytest.raises(SystemExit):
        reconstruct_main([str(astronaut_file), "--output", out, "--resolution", "100"])
    assert main(["no-such-command"]) == 2


def test_python_dash_m_shows_a_progress_bar_and_no_traceback(weights, corpus, astronaut_file, tmp_path):
    env = dict(os.environ, PYTHONPATH=str(REPO), OMP_NUM_THREADS="1")
    photos = [str(astronaut_file), str(corpus["text.jpg"])]
    command = [sys.executable, "-m", "lap_model.cli", "reconstruct", *photos,
               "--output", str(tmp_path / "out"), "--weights", weights, "--resolution", "64"]  # fmt: skip
    done = subprocess.run(command, capture_output=True, text=True, env=env, timeout=120)
    assert done.returncode == 1
    assert f"error: {corpus['text.jpg']}: not an image" in done.stderr
    assert "100% done" in done.stderr and "Traceback" not in done.stderr
    assert (tmp_path / "out" / "astronaut" / "mesh.obj").is_file()
