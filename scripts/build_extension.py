#!/usr/bin/env python3
"""Build the LAP Face Blender extension: an installable .zip per platform.

    python scripts/build_extension.py                          # this platform, all dependencies bundled
    python scripts/build_extension.py --platform linux-x64 --platform windows-x64 --platform macos-arm64
    python scripts/build_extension.py --wheels-dir ./wheels    # offline: dependency wheels from a folder
    python scripts/build_extension.py --bundle model           # only lap_model (PyTorch etc. already
                                                               # importable in Blender's Python)

The package (see docs/blender.md):

* the zip root holds ``blender_manifest.toml`` and the add-on (``lap_blender_addon``'s files, so its
  ``__init__.py`` is at the root);
* ``wheels/lap_face_model-<version>-py3-none-any.whl`` carries ``lap_model`` with its shipped weights
  (``lap_model/weights/*.safetensors``, registry) and data assets.  Blender installs extension wheels
  into its own site-packages, so the add-on imports ``lap_model`` as a top-level package, exactly as in
  a checkout (``lap_model`` uses absolute imports of itself, so it cannot be vendored as a sub-package);
* with ``--bundle all`` (default) the dependency wheels for each platform: torch (CPU build, from the
  PyTorch CPU index), its pure-Python requirements, opencv-python-headless < 4.12 (the last built
  against numpy 1.x), pillow, pillow-heif (HEIC photos), safetensors.
  numpy is not bundled: Blender ships it (numpy 1.26 in Blender 4.2 to 5.0).  Wheels are for CPython
  3.11, Blender 4.2 to 5.0; the manifest then says blender_version_max = "5.1.0".

The manifest's ``wheels`` and ``platforms`` are filled in here, and Blender's own extension tool
(``blender_ext.py``, shipped in the bpy module and in Blender) builds the zip, one per platform with
``--split-platforms``, and validates it.
"""

from __future__ import annotations

import argparse
import base64
import hashlib
import importlib.util
import platform
import re
import shutil
import subprocess
import sys
import tempfile
import zipfile
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
ADDON_DIR = REPO / "lap_blender_addon"
MODEL_DIR = REPO / "lap_model"
MANIFEST = REPO / "blender_manifest.toml"

TORCH_VERSION = "2.13.0"
TORCH_CPU_INDEX = "https://download.pytorch.org/whl/cpu"
# What lap_model needs at run time beside numpy; torch's own requirements are pure Python.
TORCH_REQUIREMENTS = (
    "filelock",
    "fsspec",
    "jinja2",
    "markupsafe",
    "networkx",
    "setuptools",
    "sympy",
    "mpmath",
    "typing-extensions",
    "tqdm",  # lap_model's console scripts
)
# opencv-python-headless 4.12+ needs numpy >= 2, but Blender 4.2 to 5.0 ship numpy 1.26.
# MediaPipe 0.10.21 bundles its face detector and FaceMesh models (the landmark prior).  Its declared
# requirements (opencv-contrib, jax, ...) are not what it imports: like everything here it is fetched
# with --no-deps, beside the few packages it really imports.
MEDIAPIPE_REQUIREMENTS = ("mediapipe==0.10.21", "protobuf>=4.25.3,<5", "absl-py", "flatbuffers", "attrs")
OTHER_REQUIREMENTS = (
    "opencv-python-headless>=4.8,<4.12", "pillow", "pillow-heif", "safetensors", "scipy>=1.11",
    *MEDIAPIPE_REQUIREMENTS,
)  # fmt: skip  (scipy: the full head's fit, lap_model.head)
REQUIRED_DISTS = ("torch", *[re.split(r"[<>=]", r)[0] for r in TORCH_REQUIREMENTS + OTHER_REQUIREMENTS])

# Blender platform -> pip --platform tags (newest first is not needed: pip tries them all).
PIP_PLATFORMS = {
    "linux-x64": ("manylinux_2_28_x86_64", "manylinux_2_17_x86_64", "manylinux2014_x86_64"),
    "linux-arm64": ("manylinux_2_28_aarch64", "manylinux_2_17_aarch64", "manylinux2014_aarch64"),
    "windows-x64": ("win_amd64",),
    "windows-arm64": ("win_arm64",),
    "macos-arm64": ("macosx_14_0_arm64", "macosx_13_0_arm64", "macosx_12_0_arm64", "macosx_11_0_arm64"),
}
EXCLUDE_NAMES = {"__pycache__", ".pytest_cache", ".ruff_cache"}
EXCLUDE_SUFFIXES = {".pyc", ".pyo"}


def current_platform() -> str:
    machine = platform.machine().lower()
    arch = "arm64" if machine in ("arm64", "aarch64") else "x64"
    system = {"linux": "linux", "win32": "windows", "darwin": "macos"}.get(sys.platform, sys.platform)
    return f"{system}-{arch}"


def read_version(init_py: Path) -> str:
    match = re.search(r'^__version__\s*=\s*"([^"]+)"', init_py.read_text(), re.M)
    if not match:
        raise SystemExit(f"{init_py}: no __version__ found")
    return match.group(1)


# -- the lap_model wheel ------------------------------------------------------------------------------


def _model_files() -> list[Path]:
    """lap_model's modules and the package data pyproject ships (weights, registry, data assets)."""
    files = []
    for path in sorted(MODEL_DIR.rglob("*")):
        rel = path.relative_to(MODEL_DIR)
        if (
            not path.is_file()
            or any(part in EXCLUDE_NAMES for part in rel.parts)
            or path.suffix in EXCLUDE_SUFFIXES
        ):
            continue
        if path.suffix == ".py":
            files.append(path)
        elif rel.parts[0] == "weights" and path.suffix in (".safetensors", ".json"):
            files.append(path)
        elif rel.parts[:2] in (("data", "assets"), ("head", "assets")):
            files.append(path)
    return files


def _record_hash(data: bytes) -> str:
    return "sha256=" + base64.urlsafe_b64encode(hashlib.sha256(data).digest()).rstrip(b"=").decode()


def build_model_wheel(out_dir: Path) -> Path:
    """A pure-Python wheel of lap_model (PEP 427), written without setuptools."""
    version = read_version(MODEL_DIR / "__init__.py")
    dist = "lap_face_model"
    info = f"{dist}-{version}.dist-info"
    wheel_path = out_dir / f"{dist}-{version}-py3-none-any.whl"
    metadata = (
        "Metadata-Version: 2.1\n"
        f"Name: lap-face-model\nVersion: {version}\n"
        "Summary: LAP Face model package (lap_model), bundled into the LAP Face Blender extension\n"
        "License: GPL-3.0-or-later\nRequires-Python: >=3.11\n"
        f"Requires-Dist: torch=={TORCH_VERSION}\nRequires-Dist: numpy<2,>=1.26\n"
        "Requires-Dist: opencv-python-headless<5,>=4.8\nRequires-Dist: pillow>=10\n"
        "Requires-Dist: pillow-heif>=1\n"
        "Requires-Dist: safetensors>=0.4\nRequires-Dist: tqdm>=4.66\nRequires-Dist: scipy>=1.11\n"
        "Requires-Dist: protobuf<5,>=4.25.3\nRequires-Dist: absl-py\nRequires-Dist: flatbuffers\n"
        "Requires-Dist: attrs\n"
    )
    wheel_meta = (
        "Wheel-Version: 1.0\nGenerator: lap-face build_extension.py\n"
        "Root-Is-Purelib: true\nTag: py3-none-any\n"
    )
    entries: list[tuple[str, bytes]] = [
        (f"lap_model/{p.relative_to(MODEL_DIR).as_posix()}", p.read_bytes()) for p in _model_files()
    ]
    entries += [
        (f"{info}/METADATA", metadata.encode()),
        (f"{info}/WHEEL", wheel_meta.encode()),
        (f"{info}/top_level.txt", b"lap_model\n"),
    ]
    record = (
        "".join(f"{name},{_record_hash(data)},{len(data)}\n" for name, data in entries) + f"{info}/RECORD,,\n"
    )
    out_dir.mkdir(parents=True, exist_ok=True)
    with zipfile.ZipFile(wheel_path, "w", compression=zipfile.ZIP_DEFLATED) as zf:
        for name, data in entries:
            zf.writestr(zipfile.ZipInfo(name, date_time=(2024, 1, 1, 0, 0, 0)), data, zipfile.ZIP_DEFLATED)
        zf.writestr(
            zipfile.ZipInfo(f"{info}/RECORD", date_time=(2024, 1, 1, 0, 0, 0)), record, zipfile.ZIP_DEFLATED
        )
    return wheel_path


# -- dependency wheels --------------------------------------------------------------------------------


def _dist_name(wheel: Path) -> str:
    return re.sub(r"[-_.]+", "-", wheel.name.split("-")[0]).lower()


def _tag_platforms(tag: str) -> set[str]:
    if tag == "any":
        return {"any"}
    if tag.startswith(("manylinux", "musllinux", "linux")):
        return (
            {"linux-x64"} if tag.endswith("x86_64") else {"linux-arm64"} if tag.endswith("aarch64") else set()
        )
    if tag.startswith("macosx"):
        return (
            {"macos-arm64", "macos-x64"}
            if tag.endswith("universal2")
            else (
                {"macos-arm64"}
                if tag.endswith("arm64")
                else {"macos-x64"}
                if tag.endswith("x86_64")
                else set()
            )
        )
    return {"win_amd64": {"windows-x64"}, "win_arm64": {"windows-arm64"}}.get(tag, set())


def _wheel_platforms(wheel: Path) -> set[str]:
    """Blender platforms a wheel file runs on ({"any"} for pure wheels)."""
    found: set[str] = set()
    for tag in wheel.stem.split("-")[-1].split("."):
        found |= _tag_platforms(tag)
    return found


def _wheel_python_ok(wheel: Path, python_version: str) -> bool:
    py, abi = wheel.stem.split("-")[-3:-1]
    cp = "cp" + python_version.replace(".", "")
    return any(
        t in ("py3", cp) or (t.startswith("cp3") and abi == "abi3" and int(t[3:]) <= int(cp[3:]))
        for t in py.split(".")
    )


def download_wheels(dest: Path, platforms: list[str], python_version: str) -> None:
    """pip download the dependency wheels for each platform into ``dest`` (binary only, no install)."""
    dest.mkdir(parents=True, exist_ok=True)
    pure = [*TORCH_REQUIREMENTS]
    base = [
        sys.executable,
        "-m",
        "pip",
        "download",
        "--only-binary=:all:",
        "--no-deps",
        "--dest",
        str(dest),
        "--python-version",
        python_version,
        "--implementation",
        "cp",
    ]
    subprocess.run([*base, *pure], check=True)
    for plat in platforms:
        tags = [a for t in PIP_PLATFORMS[plat] for a in ("--platform", t)]
        subprocess.run([*base, *tags, "--index-url", TORCH_CPU_INDEX, f"torch=={TORCH_VERSION}"], check=True)
        subprocess.run([*base, *tags, *OTHER_REQUIREMENTS], check=True)


def pick_wheels(wheels_dir: Path, platforms: list[str], python_version: str) -> list[Path]:
    """The dependency wheels of ``wheels_dir`` needed for ``platforms``; SystemExit naming what is missing."""
    chosen, missing = [], []
    candidates = [w for w in sorted(wheels_dir.glob("*.whl")) if _wheel_python_ok(w, python_version)]
    for dist in REQUIRED_DISTS:
        dist_key = dist.lower().replace("_", "-")
        mine = [w for w in candidates if _dist_name(w) == dist_key]
        for plat in platforms:
            fits = [w for w in mine if _wheel_platforms(w) & {plat, "any"}]
            if not fits:
                missing.append(f"{dist} ({plat}, Python {python_version})")
            else:
                chosen.append(fits[-1])
    if missing:
        raise SystemExit(
            f"missing wheels in {wheels_dir}: {', '.join(missing)}; add them (pip download "
            f"--only-binary=:all: --no-deps ...) or drop --wheels-dir to download"
        )
    return sorted(set(chosen))


# -- staging and building -----------------------------------------------------------------------------


def _copy_addon(stage: Path) -> None:
    for path in sorted(ADDON_DIR.rglob("*")):
        rel = path.relative_to(ADDON_DIR)
        if (
            any(part in EXCLUDE_NAMES for part in rel.parts)
            or path.suffix in EXCLUDE_SUFFIXES
            or not path.is_file()
        ):
            continue
        target = stage / rel
        target.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(path, target)


def staged_manifest(wheels: list[str], platforms: list[str] | None, version_max: str | None) -> str:
    """The repository manifest with ``wheels``, ``platforms`` and ``blender_version_max`` inserted before
    the first table (TOML keys of the top level must precede tables)."""
    text = MANIFEST.read_text()
    extra = []
    if version_max:
        extra.append(f'blender_version_max = "{version_max}"')
    if platforms:
        extra.append("platforms = [" + ", ".join(f'"{p}"' for p in platforms) + "]")
    if wheels:
        extra.append("wheels = [\n" + "".join(f'  "{w}",\n' for w in wheels) + "]")
    block = "\n".join(extra) + "\n\n"
    match = re.search(r"^\[", text, re.M)
    return text[: match.start()] + block + text[match.start() :] if match else text + "\n" + block


def blender_ext_tool(explicit: str | None) -> Path:
    """Blender's extension command line tool (inside the bpy module, or a Blender install)."""
    if explicit:
        return Path(explicit)
    spec = importlib.util.find_spec("bpy")
    if spec is None or spec.origin is None:
        raise SystemExit(
            "cannot find Blender's blender_ext.py: pip install bpy==5.0.1, or pass --blender-ext "
            "<blender>/<version>/scripts/addons_core/bl_pkg/cli/blender_ext.py"
        )
    root = Path(spec.origin).parent
    hits = sorted(root.glob("*/scripts/addons_core/bl_pkg/cli/blender_ext.py"))
    if not hits:
        raise SystemExit(f"no blender_ext.py under {root}; pass --blender-ext")
    return hits[-1]


def build(args) -> list[Path]:
    platforms = args.platform or [current_platform()]
    for p in platforms:
        if p not in PIP_PLATFORMS:
            raise SystemExit(
                f"unsupported platform {p!r}; choose from {', '.join(PIP_PLATFORMS)} (PyTorch has no "
                f"current wheels for macOS on Intel)"
            )
    out_dir = Path(args.output_dir).resolve()
    out_dir.mkdir(parents=True, exist_ok=True)
    tool = blender_ext_tool(args.blender_ext)
    with tempfile.TemporaryDirectory(prefix="lap_face_ext_") as tmp:
        stage = Path(tmp) / "lap_face"
        stage.mkdir()
        _copy_addon(stage)
        wheel_dir = stage / "wheels"
        model_wheel = build_model_wheel(wheel_dir)
        deps: list[Path] = []
        if args.bundle == "all":
            source = Path(args.wheels_dir).resolve() if args.wheels_dir else Path(tmp) / "downloads"
            if not args.wheels_dir:
                download_wheels(source, platforms, args.python_version)
            deps = pick_wheels(source, platforms, args.python_version)
            for w in deps:
                shutil.copy2(w, wheel_dir / w.name)
        wheels = [f"./wheels/{model_wheel.name}", *[f"./wheels/{w.name}" for w in deps]]
        platform_specific = any(_wheel_platforms(w) != {"any"} for w in deps)
        version_max = "5.1.0" if args.bundle == "all" and args.python_version == "3.11" else None
        (stage / "blender_manifest.toml").write_text(
            staged_manifest(wheels, platforms if platform_specific else None, version_max)
        )
        before = set(out_dir.glob("*.zip"))
        cmd = [sys.executable, str(tool), "build", "--source-dir", str(stage), "--output-dir", str(out_dir)]
        if platform_specific and len(platforms) > 1:
            cmd.append("--split-platforms")
        expected = _expected_zips(out_dir, platforms if platform_specific and len(platforms) > 1 else None)
        clash = [str(z) for z in expected if z.exists()]
        if clash and not args.overwrite:
            raise SystemExit(f"not overwriting {', '.join(clash)}; pass --overwrite or another --output-dir")
        for z in clash:
            z.unlink()
        subprocess.run(cmd, check=True)
        made = sorted(set(out_dir.glob("*.zip")) - before | {z for z in expected if z.exists()})
    for z in made:
        subprocess.run([sys.executable, str(tool), "validate", str(z)], check=True)
    return made


def _expected_zips(out_dir: Path, split_platforms: list[str] | None) -> list[Path]:
    version = re.search(r'^version\s*=\s*"([^"]+)"', MANIFEST.read_text(), re.M).group(1)
    if not split_platforms:
        return [out_dir / f"lap_face-{version}.zip"]
    return [out_dir / f"lap_face-{version}-{p.replace('-', '_')}.zip" for p in split_platforms]


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--output-dir", default=str(REPO / "dist"), help="where the zip(s) go (default: dist/)")
    p.add_argument(
        "--platform",
        action="append",
        choices=sorted(PIP_PLATFORMS),
        help="Blender platform to build for (repeat for several; default: this machine's)",
    )
    p.add_argument(
        "--bundle",
        choices=("all", "model"),
        default="all",
        help="all: lap_model + PyTorch, OpenCV, Pillow, safetensors wheels; model: lap_model only",
    )
    p.add_argument("--wheels-dir", help="take dependency wheels from this folder instead of downloading")
    p.add_argument("--python-version", default="3.11", help="Blender's Python (3.11 for Blender 4.2 to 5.0)")
    p.add_argument(
        "--blender-ext", help="path of Blender's blender_ext.py (default: the one in the bpy module)"
    )
    p.add_argument("--overwrite", action="store_true", help="replace zips already in the output folder")
    args = p.parse_args(argv)
    for z in build(args):
        print(f"built {z} ({z.stat().st_size / 1e6:.1f} MB)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
