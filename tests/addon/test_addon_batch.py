"""The batch entry in a subprocess: a folder with a bad photo and a face-less photo in it."""

import csv
import json
import os
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest
from bad_inputs.corpus import SPECIAL_FILES, exif_rotated_avif, exif_rotated_heic, make_special_files
from skimage import data

ROOT = Path(__file__).resolve().parents[2]


def _env(tmp_path):
    env = dict(os.environ)
    env["BLENDER_USER_RESOURCES"] = str(tmp_path / "blender_user")
    env["OMP_NUM_THREADS"] = "1"
    env["PYTHONPATH"] = str(ROOT)
    return env


@pytest.fixture
def photo_folder(tmp_path):
    src = tmp_path / "photos"
    (src / "anna").mkdir(parents=True)
    face = np.ascontiguousarray(data.astronaut()[..., ::-1])
    cv2.imwrite(str(src / "anna" / "a1.png"), face)
    cv2.imwrite(str(src / "anna" / "a2.jpg"), np.ascontiguousarray(face[:, ::-1]))
    (src / "anna" / "broken.jpg").write_bytes(b"not a jpeg at all")
    cv2.imwrite(str(src / "solo.png"), cv2.resize(face, (320, 320)))
    cv2.imwrite(str(src / "wall.png"), np.full((200, 200, 3), 128, np.uint8))  # no face in it
    return src


def test_batch_goes_on_past_bad_photos(photo_folder, tmp_path, weights_path):
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "lap_blender_addon.batch", str(photo_folder), str(out), "--resolution", "64",
           "--texture-size", "256"]
    if weights_path:
        cmd += ["--weights", weights_path]
    run = subprocess.run(cmd, cwd=ROOT, env=_env(tmp_path), capture_output=True, text=True, timeout=300)
    assert run.returncode == 1, run.stdout + run.stderr  # not everything succeeded

    report = json.loads((out / "report.json").read_text())
    rows = {r["person"]: r for r in report["results"]}
    assert set(rows) == {"anna", "solo", "wall"}
    anna, solo, wall = rows["anna"], rows["solo"], rows["wall"]
    assert anna["status"] == "partial" and len(anna["used_photos"]) == 2
    assert any("broken.jpg" in e and "not an image" in e for e in anna["errors"])
    assert solo["status"] == "ok" and not solo["errors"]
    assert wall["status"] == "failed" and "no face" in wall["errors"][0]
    for person in ("anna", "solo"):
        files = sorted(p.name for p in (out / person).iterdir())
        assert files == sorted(
            f"{person}{s}" for s in (".blend", ".glb", ".obj", ".mtl", ".fbx", "_albedo.png")
        )
        albedo = cv2.imread(str(out / person / f"{person}_albedo.png"))
        assert albedo.shape == (256, 256, 3), person  # --texture-size reached the material and the export
        t = rows[person]["timings"]
        for stage in ("load photos", "detect", "model", "mesh", "scene build", "export GLB"):
            assert t[stage] > 0, (person, stage)
    assert not (out / "wall").exists()
    assert (report["succeeded"], report["partial"], report["failed"]) == (1, 1, 1)
    with open(out / "report.csv", newline="") as fh:
        table = list(csv.DictReader(fh))
    assert [r["person"] for r in table] == ["anna", "solo", "wall"]
    assert "broken.jpg" in table[0]["errors"] and float(table[1]["model (s)"]) > 0

    # the .blend opens with the scene ready: camera set, images packed
    check = (
        "import bpy, sys; bpy.ops.wm.open_mainfile(filepath=sys.argv[1]); s = bpy.context.scene; "
        "print('CAM', s.camera is not None, 'PACKED', all(i.packed_file is not None for i in bpy.data.images "
        "if i.source == 'FILE'), 'FACES', len([o for o in s.objects if o.type == 'MESH']))"
    )
    opened = subprocess.run(
        [sys.executable, "-c", check, str(out / "solo" / "solo.blend")],
        env=_env(tmp_path),
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert "CAM True PACKED True FACES 1" in opened.stdout, opened.stdout + opened.stderr

    # a second run refuses to overwrite anything
    before = {p: p.stat().st_mtime_ns for p in out.rglob("*") if p.is_file()}
    again = subprocess.run(cmd, cwd=ROOT, env=_env(tmp_path), capture_output=True, text=True, timeout=300)
    assert again.returncode == 2 and "--overwrite" in again.stderr
    assert {p: p.stat().st_mtime_ns for p in out.rglob("*") if p.is_file()} == before


def test_batch_reads_heic_and_avif_and_lists_every_skipped_file(tmp_path, weights_path):
    """A FIFO, a socket, /dev/zero and a link loop beside a good photo, other formats, a hidden file:
    each is listed with why (a FIFO once blocked the batch), and the photos, HEIC and AVIF, are made."""
    src = tmp_path / "photos"
    special = make_special_files(src / "anna")
    cv2.imwrite(str(src / "anna" / "a1.png"), np.ascontiguousarray(data.astronaut()[..., ::-1]))
    for name in ("anim.gif", "drawing.svg", "scan.pdf", "notes.txt", ".DS_Store"):
        (src / "anna" / name).write_bytes(b"not a photo")
    exif_rotated_heic(src / "iphone.heic")
    exif_rotated_avif(src / "phone.avif")
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "lap_blender_addon.batch", str(src), str(out), "--resolution", "64",
           "--texture-size", "64", "--formats", "glb"]  # fmt: skip
    if weights_path:
        cmd += ["--weights", weights_path]
    run = subprocess.run(cmd, cwd=ROOT, env=_env(tmp_path), capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stdout + run.stderr  # skipped files are no photos: listed, not failed

    report = json.loads((out / "report.json").read_text())
    statuses = {r["person"]: r["status"] for r in report["results"]}
    assert statuses == {"anna": "ok", "iphone": "ok", "phone": "ok"}
    for person in ("anna", "iphone", "phone"):
        assert (out / person / f"{person}.glb").stat().st_size > 10_000
    reasons = {Path(s["file"]).name: s["reason"] for s in report["skipped"]}
    formats = {name: "not a photo format" for name in ("anim.gif", "drawing.svg", "scan.pdf", "notes.txt")}
    expected = {**SPECIAL_FILES, **formats, ".DS_Store": "hidden"}
    assert set(reasons) == set(expected)
    for name, phrase in expected.items():
        assert phrase in reasons[name], (name, reasons[name])
        assert f"[lap batch] skipped {src / 'anna' / name}: " in run.stdout
    assert str(special["fifo.jpg"]) not in " ".join(report["results"][0]["photos"])
    assert f"{len(expected)} file(s) skipped" in run.stdout


def test_batch_usage_errors(tmp_path):
    from lap_blender_addon import batch

    assert batch.run([str(tmp_path / "missing"), str(tmp_path / "out")]) == batch.EXIT_USAGE
    (tmp_path / "empty").mkdir()
    assert batch.run([str(tmp_path / "empty"), str(tmp_path / "out")]) == batch.EXIT_USAGE
    assert batch.run([str(tmp_path), str(tmp_path / "out"), "--formats", "stl"]) == batch.EXIT_USAGE


def test_find_people(tmp_path):
    from lap_blender_addon.batch import find_people

    (tmp_path / "bob").mkdir()
    for name in ("b2.jpg", "b1.png", "notes.txt"):
        (tmp_path / "bob" / name).write_bytes(b"x")
    (tmp_path / "empty").mkdir()
    (tmp_path / "carol.jpg").write_bytes(b"x")
    (tmp_path / "bob.png").write_bytes(b"x")  # a loose photo whose name clashes with a folder
    (tmp_path / "dave.heic").write_bytes(b"x")
    (tmp_path / "erin.AVIF").write_bytes(b"x")
    (tmp_path / "frank.gif").write_bytes(b"x")
    skipped = []
    people = find_people(tmp_path, skipped)
    assert [(n, [p.name for p in ps]) for n, ps in people] == [
        ("bob", ["b1.png", "b2.jpg"]),
        ("bob_", ["bob.png"]),
        ("carol", ["carol.jpg"]),
        ("dave", ["dave.heic"]),
        ("erin", ["erin.AVIF"]),
    ]
    assert [(p.name, r.split(" (")[0]) for p, r in skipped] == [
        ("notes.txt", "not a photo format LAP Face reads"),
        ("frank.gif", "not a photo format LAP Face reads"),
    ]
