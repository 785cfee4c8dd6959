"""The extension package: build, validate with Blender's tool, install and enable, run from the install."""

import importlib.util
import os
import subprocess
import sys
import tomllib
import zipfile
from pathlib import Path

import pytest

import lap_model

ROOT = Path(__file__).resolve().parents[2]
spec = importlib.util.spec_from_file_location("build_extension", ROOT / "scripts" / "build_extension.py")
build_extension = importlib.util.module_from_spec(spec)
spec.loader.exec_module(build_extension)


@pytest.fixture(scope="module")
def package(tmp_path_factory):
    """Built for this platform without bundled PyTorch/OpenCV (the bpy module's Python has them; a
    download of the 190 MB torch wheel is not possible offline): lap_model rides in its own wheel."""
    out = tmp_path_factory.mktemp("dist")
    run = subprocess.run(
        [
            sys.executable,
            str(ROOT / "scripts" / "build_extension.py"),
            "--bundle",
            "model",
            "--output-dir",
            str(out),
        ],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert run.returncode == 0, run.stdout + run.stderr
    (zip_path,) = out.glob("*.zip")
    return zip_path


def test_zip_layout_and_manifest(package):
    with zipfile.ZipFile(package) as zf:
        names = set(zf.namelist())
        manifest = tomllib.loads(zf.read("blender_manifest.toml").decode())
        wheel_name = next(n for n in names if n.startswith("wheels/lap_face_model-"))
        wheel_bytes = zf.read(wheel_name)
    assert {"blender_manifest.toml", "__init__.py", "panels.py", "operators/reconstruct.py"} <= names
    assert not any("__pycache__" in n for n in names)
    assert manifest["id"] == "lap_face" and manifest["type"] == "add-on"
    assert manifest["version"] == lap_model.__version__
    assert manifest["schema_version"] == "1.0.0" and manifest["blender_version_min"] == "4.2.0"
    assert manifest["license"] == ["SPDX:GPL-3.0-or-later"]
    assert set(manifest["permissions"]) == {"files"}  # no network
    assert manifest["wheels"] == [f"./{wheel_name}"]
    # the lap_model wheel carries the package and, when present, the shipped weights
    import io

    with zipfile.ZipFile(io.BytesIO(wheel_bytes)) as wf:
        inner = set(wf.namelist())
    assert {"lap_model/__init__.py", "lap_model/reconstruct.py", "lap_model/mesh.py"} <= inner
    shipped = {f"lap_model/weights/{p.name}" for p in (ROOT / "lap_model" / "weights").glob("*.safetensors")}
    assert shipped <= inner
    assert any(n.endswith(".dist-info/RECORD") for n in inner)


def test_blender_tool_validates_the_zip(package):
    tool = build_extension.blender_ext_tool(None)
    run = subprocess.run(
        [sys.executable, str(tool), "validate", str(package)], capture_output=True, text=True, timeout=120
    )
    assert run.returncode == 0 and "Success" in run.stdout, run.stdout + run.stderr


def test_install_enable_and_run_from_the_installed_extension(package, tmp_path, astronaut_png, weights_path):
    env = dict(os.environ, BLENDER_USER_RESOURCES=str(tmp_path / "user"), OMP_NUM_THREADS="1")
    env.pop("PYTHONPATH", None)
    install = (
        "import bpy, sys\n"
        "r = bpy.ops.extensions.package_install_files(repo='user_default', filepath=sys.argv[1], "
        "enable_on_install=True)\n"
        "import lap_model\n"
        "print('RESULT', r, 'ENABLED', 'bl_ext.user_default.lap_face' in bpy.context.preferences.addons, "
        "'LAP', hasattr(bpy.types.Scene, 'lap'), 'MODEL', lap_model.__file__)\n"
    )
    run = subprocess.run(
        [sys.executable, "-c", install, str(package)],
        cwd=tmp_path,
        env=env,
        capture_output=True,
        text=True,
        timeout=180,
    )
    assert "RESULT {'FINISHED'} ENABLED True LAP True" in run.stdout, run.stdout + run.stderr
    model_path = run.stdout.split("MODEL ")[1].strip()
    assert "extensions" in model_path and str(ROOT) not in model_path  # lap_model came from the wheel
    # the documented batch command for an installed extension
    photos = tmp_path / "photos"
    photos.mkdir()
    os.symlink(astronaut_png, photos / "astronaut.png")
    args = [str(photos), str(tmp_path / "out"), "--resolution", "64", "--formats", "glb"]
    if weights_path:
        args += ["--weights", weights_path]
    expr = f"import bpy; import bl_ext.user_default.lap_face.batch as b; b.main({args!r})"
    run = subprocess.run(
        [sys.executable, "-c", expr], cwd=tmp_path, env=env, capture_output=True, text=True, timeout=300
    )
    assert run.returncode == 0, run.stdout + run.stderr
    assert (tmp_path / "out" / "astronaut" / "astronaut.glb").is_file()
    # the extension wrote nothing into its own folder
    ext_dir = tmp_path / "user" / "extensions" / "user_default" / "lap_face"
    with zipfile.ZipFile(package) as zf:
        shipped = {n for n in zf.namelist() if not n.endswith("/")}
    present = {
        p.relative_to(ext_dir).as_posix()
        for p in ext_dir.rglob("*")
        if p.is_file() and "__pycache__" not in p.parts
    }
    assert present <= shipped, present - shipped


def test_wheel_selection_per_platform(tmp_path):
    names = [
        "torch-2.13.0+cpu-cp311-cp311-manylinux_2_28_x86_64.whl",
        "torch-2.13.0-cp311-none-macosx_11_0_arm64.whl",
        "torch-2.13.0+cpu-cp311-cp311-win_amd64.whl",
        "torch-2.13.0+cpu-cp313-cp313-win_amd64.whl",
        "opencv_python_headless-4.11.0.86-cp37-abi3-manylinux_2_17_x86_64.manylinux2014_x86_64.whl",
        "opencv_python_headless-4.11.0.86-cp37-abi3-win_amd64.whl",
        "pillow-11.0.0-cp311-cp311-manylinux_2_28_x86_64.whl",
        "pillow-11.0.0-cp311-cp311-win_amd64.whl",
        "pillow_heif-1.9.0-cp311-cp311-manylinux_2_27_x86_64.manylinux_2_28_x86_64.whl",
        "pillow_heif-1.9.0-cp311-cp311-win_amd64.whl",
        "safetensors-0.5.0-cp38-abi3-manylinux_2_17_x86_64.manylinux2014_x86_64.whl",
        "safetensors-0.5.0-cp38-abi3-win_amd64.whl",
        "mediapipe-0.10.21-cp311-cp311-manylinux_2_28_x86_64.whl",
        "mediapipe-0.10.21-cp311-cp311-win_amd64.whl",
        "protobuf-4.25.8-cp37-abi3-manylinux2014_x86_64.whl",
        "protobuf-4.25.8-cp310-abi3-win_amd64.whl",
        "scipy-1.15.3-cp311-cp311-manylinux_2_17_x86_64.manylinux2014_x86_64.whl",
        "scipy-1.15.3-cp311-cp311-win_amd64.whl",
        *[
            f"{d}-1.0-py3-none-any.whl"
            for d in (
                "filelock",
                "fsspec",
                "jinja2",
                "networkx",
                "setuptools",
                "sympy",
                "mpmath",
                "typing_extensions",
                "absl_py",
                "tqdm",
                "flatbuffers",
                "attrs",
            )
        ],
        "MarkupSafe-3.0.2-cp311-cp311-manylinux_2_17_x86_64.manylinux2014_x86_64.whl",
        "MarkupSafe-3.0.2-cp311-cp311-win_amd64.whl",
    ]
    for n in names:
        (tmp_path / n).write_bytes(b"")
    picked = {p.name for p in build_extension.pick_wheels(tmp_path, ["linux-x64", "windows-x64"], "3.11")}
    assert "torch-2.13.0+cpu-cp311-cp311-win_amd64.whl" in picked and not any("cp313" in n for n in picked)
    assert not any("macosx" in n for n in picked)
    assert len([n for n in picked if n.startswith("torch")]) == 2
    with pytest.raises(SystemExit, match="torch \\(macos-arm64"):
        (tmp_path / "torch-2.13.0-cp311-none-macosx_11_0_arm64.whl").unlink()
        build_extension.pick_wheels(tmp_path, ["macos-arm64"], "3.11")
    # the staged manifest gets wheels, platforms and the Blender range of Python 3.11
    text = build_extension.staged_manifest(["./wheels/a.whl"], ["linux-x64"], "5.1.0")
    m = tomllib.loads(text)
    assert m["wheels"] == ["./wheels/a.whl"] and m["platforms"] == ["linux-x64"]
    assert m["blender_version_max"] == "5.1.0" and m["permissions"]["files"]
