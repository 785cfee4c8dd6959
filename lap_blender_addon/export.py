"""Export one LAP Face collection as assets: .blend (packed images), .glb, .obj + .mtl + textures, .fbx.

Files are named ``<stem>.<ext>`` in one folder; textures are written beside them as
``<stem>_albedo.png`` (and ``<stem>_normal.png``).  Nothing is overwritten unless ``overwrite=True``:
every target is checked before the first file is written.  The asset formats get the face mesh and its
material only (Y up, the face looking along +Z, as glTF / OBJ / FBX expect); the .blend holds the
whole collection (face, material, sun, camera, world) with its images packed.

Each format is one small writer in the table :data:`WRITERS` (as glTF-Blender-IO keeps one exporter per
concern): a new format is a new writer and a row, nothing else.
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import bpy

from . import keys
from .builders.images import compress
from .scene import reconstruction_images


class ExportError(Exception):
    """An export cannot proceed; the message says what to do."""


def planned_files(folder: str | os.PathLike, stem: str, formats, has_normal: bool = False,
                  has_head: bool = False, has_eyes: bool = False) -> list[Path]:  # fmt: skip
    """Every file an export of ``formats`` will write (``has_head``: a head's atlas beside the relief's;
    ``has_eyes``: a head's eye texture)."""
    folder = Path(folder)
    files = [folder / f"{stem}{suffix}" for fmt in formats for suffix in WRITERS[fmt].suffixes]
    if any(WRITERS[fmt].textures for fmt in formats):
        files.append(folder / f"{stem}_albedo.png")
        if has_normal:
            files.append(folder / f"{stem}_normal.png")
        if has_head:
            files.append(folder / f"{stem}_head_albedo.png")
        if has_eyes:
            files.append(folder / f"{stem}_head_eyes.png")
    return files


def _images(coll) -> dict[str, bpy.types.Image]:
    """The textures an asset carries: the albedo and, when the material has one, the normal map."""
    out = {}
    albedo = coll.get(keys.ALBEDO)
    if albedo is not None:
        out["albedo"] = albedo
    node = keys.material_node(coll.get(keys.FACE_OBJECT), keys.NODE_NORMAL)
    if node is not None and node.image is not None:
        out["normal"] = node.image
    head_albedo = coll.get(keys.HEAD_ALBEDO)
    if head_albedo is not None and head_albedo != albedo:  # a head beside the relief: its own atlas
        out["head_albedo"] = head_albedo
    if coll.get(keys.HEAD_EYES) is not None:
        out["head_eyes"] = coll[keys.HEAD_EYES]
    return out


def _save_texture(img: bpy.types.Image, path: Path) -> None:
    """Write ``img`` to ``path`` as PNG without changing the image datablock."""
    copy = img.copy()
    try:
        copy.filepath_raw = str(path)
        copy.file_format = "PNG"
        copy.save()
    finally:
        bpy.data.images.remove(copy)


class _TexturesOnDisk:
    """For OBJ / FBX, whose exporters reference image files: point the images at the files written beside
    the asset for the duration of the export, then restore them."""

    def __init__(self, images: dict[str, bpy.types.Image], paths: dict[str, Path]):
        self.images, self.paths, self.saved = images, paths, {}

    def __enter__(self):
        for key, img in self.images.items():
            self.saved[key] = img.filepath_raw
            img.filepath_raw = str(self.paths[key])
        return self

    def __exit__(self, *exc):
        for key, img in self.images.items():
            img.filepath_raw = self.saved[key]
        return False


@dataclass(frozen=True)
class _Job:
    """One export: what every format writer needs."""

    coll: bpy.types.Collection
    folder: Path
    stem: str
    images: dict[str, bpy.types.Image]
    blend_whole_file: bool

    def path(self, suffix: str) -> Path:
        return self.folder / f"{self.stem}{suffix}"

    @property
    def texture_paths(self) -> dict[str, Path]:
        return {key: self.path(f"_{key}.png") for key in self.images}


def _write_blend_format(job: _Job) -> list[Path]:
    path = job.path(".blend")
    if job.blend_whole_file:
        bpy.ops.wm.save_as_mainfile(filepath=str(path), copy=True, compress=True, check_existing=False)
    else:
        _write_blend(job.coll, path)
    return [path]


def _write_glb(job: _Job) -> list[Path]:
    path = job.path(".glb")
    bpy.ops.export_scene.gltf(
        filepath=str(path), export_format="GLB", collection=job.coll.name, use_selection=False,
        export_cameras=False, export_lights=False, export_yup=True, export_apply=True,
        export_image_format="AUTO", export_materials="EXPORT",
        export_morph_normal=False,  # the head's 51 shape keys: positions only (importers recompute normals)
    )  # fmt: skip
    return [path]


def _write_obj(job: _Job) -> list[Path]:
    path = job.path(".obj")
    with _TexturesOnDisk(job.images, job.texture_paths):
        bpy.ops.wm.obj_export(
            filepath=str(path), collection=job.coll.name, export_selected_objects=False,
            forward_axis="NEGATIVE_Z", up_axis="Y", export_uv=True, export_normals=True,
            export_materials=True, path_mode="STRIP", apply_modifiers=True,
        )  # fmt: skip
    return [path, job.path(".mtl"), *job.texture_paths.values()]


def _write_fbx(job: _Job) -> list[Path]:
    path = job.path(".fbx")
    with _TexturesOnDisk(job.images, job.texture_paths):
        bpy.ops.export_scene.fbx(
            filepath=str(path), collection=job.coll.name, use_selection=False, object_types={"MESH"},
            axis_forward="-Z", axis_up="Y", path_mode="COPY", embed_textures=True,
            apply_unit_scale=True, use_mesh_modifiers=True,
        )  # fmt: skip
    return [path, *job.texture_paths.values()]


@dataclass(frozen=True)
class Writer:
    """One export format: the files it names (suffixes after the stem), whether its exporter reads the
    textures from disk, and the function that writes it."""

    suffixes: tuple[str, ...]
    textures: bool
    write: Callable[[_Job], list[Path]]


WRITERS: dict[str, Writer] = {
    "BLEND": Writer((".blend",), False, _write_blend_format),
    "GLB": Writer((".glb",), False, _write_glb),
    "OBJ": Writer((".obj", ".mtl"), True, _write_obj),
    "FBX": Writer((".fbx",), True, _write_fbx),
}
FORMATS = tuple(WRITERS)
EXTENSIONS = {fmt: writer.suffixes[0] for fmt, writer in WRITERS.items()}


def _checked_formats(coll, formats) -> list[str]:
    """ExportError unless ``coll`` is a LAP Face collection with its face and every format is known."""
    if not keys.is_reconstruction(coll):
        raise ExportError(f"'{coll.name}' is not a LAP Face collection; select the face of a reconstruction")
    if coll.get(keys.FACE_OBJECT) is None:
        raise ExportError(f"'{coll.name}' has lost its face object; reconstruct again")
    formats = [f.upper() for f in formats]
    unknown = [f for f in formats if f not in WRITERS]
    if unknown:
        raise ExportError(f"unknown export format(s) {unknown}; choose from {', '.join(FORMATS)}")
    return formats


def export_collection(
    coll,
    folder,
    formats=FORMATS,
    stem: str | None = None,
    overwrite: bool = False,
    blend_whole_file: bool = False,
) -> dict:
    """Export ``coll`` (a LAP Face collection) into ``folder``.  Returns {format: [paths]} and the time per
    format under the key "timings".  Raises ExportError before writing anything if a target exists.

    ``blend_whole_file`` saves the whole current file as the .blend (the batch, whose file holds just this
    reconstruction); otherwise the .blend holds the collection and what it uses, ready to append."""
    formats = _checked_formats(coll, formats)
    folder = Path(bpy.path.abspath(str(folder)))
    job = _Job(coll, folder, bpy.path.clean_name(stem or coll.name), _images(coll), blend_whole_file)
    images = job.images
    targets = planned_files(folder, job.stem, formats, has_normal="normal" in images,
                            has_head="head_albedo" in images, has_eyes="head_eyes" in images)  # fmt: skip
    existing = [str(p) for p in targets if p.exists()]
    if existing and not overwrite:
        raise ExportError(
            f"not overwriting {', '.join(existing)}; choose another folder or allow overwriting"
        )
    folder.mkdir(parents=True, exist_ok=True)
    for img in reconstruction_images(coll):  # PNG inside every format, as the exporters expect
        compress(img)
    if any(WRITERS[fmt].textures for fmt in formats):
        for key, path in job.texture_paths.items():
            _save_texture(job.images[key], path)
    written: dict = {"timings": {}}
    for fmt in formats:
        t = time.perf_counter()
        written[fmt] = WRITERS[fmt].write(job)
        written["timings"][fmt] = time.perf_counter() - t
    for fmt in formats:
        missing = [str(p) for p in written[fmt] if not Path(p).is_file()]
        if missing:
            raise ExportError(f"the {fmt} exporter did not write {', '.join(missing)}")
    return written


def _write_blend(coll, path: Path) -> None:
    """A .blend with the collection (and everything it uses, images packed), ready to append or link."""
    blocks = {coll}
    for key in keys.BLEND_EXTRAS:
        value = coll.get(key)
        if value is not None:
            blocks.add(value)
    bpy.data.libraries.write(str(path), blocks, fake_user=True, compress=True)
