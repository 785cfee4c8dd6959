"""Export one LAP Face collection as assets: .blend (packed images), .glb, .obj + .mtl + textures, .fbx.

Files are named ``<stem>.<ext>`` in one folder; textures are written beside them as
``<stem>_albedo.png`` (and ``<stem>_normal.png``).  Nothing is overwritten unless ``overwrite=True``:
every target is checked before the first file is written.  The asset formats get the face mesh and its
material only (Y up, the face looking along +Z, as glTF / OBJ / FBX expect); the .blend holds the
whole collection (face, material, sun, camera, world) with its images packed.
"""

from __future__ import annotations

import os
import time
from pathlib import Path

import bpy

from . import scene as scene_mod

FORMATS = ("BLEND", "GLB", "OBJ", "FBX")
EXTENSIONS = {"BLEND": ".blend", "GLB": ".glb", "OBJ": ".obj", "FBX": ".fbx"}


class ExportError(Exception):
    """An export cannot proceed; the message says what to do."""


def planned_files(folder: str | os.PathLike, stem: str, formats, has_normal: bool = False) -> list[Path]:
    """Every file an export of ``formats`` will write."""
    folder = Path(folder)
    files = []
    for fmt in formats:
        files.append(folder / f"{stem}{EXTENSIONS[fmt]}")
        if fmt == "OBJ":
            files.append(folder / f"{stem}.mtl")
    if any(f in ("OBJ", "FBX") for f in formats):
        files.append(folder / f"{stem}_albedo.png")
        if has_normal:
            files.append(folder / f"{stem}_normal.png")
    return files


def _images(coll) -> dict[str, bpy.types.Image]:
    out = {}
    albedo = coll.get("lap_albedo")
    if albedo is not None:
        out["albedo"] = albedo
    face = coll.get("lap_face_object")
    if face is not None and face.active_material is not None and face.active_material.node_tree is not None:
        node = face.active_material.node_tree.nodes.get("LAP Normal")
        if node is not None and node.image is not None:
            out["normal"] = node.image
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
    if not coll.get(scene_mod.MARKER):
        raise ExportError(f"'{coll.name}' is not a LAP Face collection; select the face of a reconstruction")
    face = coll.get("lap_face_object")
    if face is None:
        raise ExportError(f"'{coll.name}' has lost its face object; reconstruct again")
    formats = [f.upper() for f in formats]
    unknown = [f for f in formats if f not in FORMATS]
    if unknown:
        raise ExportError(f"unknown export format(s) {unknown}; choose from {', '.join(FORMATS)}")
    folder = Path(bpy.path.abspath(str(folder)))
    stem = bpy.path.clean_name(stem or coll.name)
    images = _images(coll)
    targets = planned_files(folder, stem, formats, has_normal="normal" in images)
    existing = [str(p) for p in targets if p.exists()]
    if existing and not overwrite:
        raise ExportError(
            f"not overwriting {', '.join(existing)}; choose another folder or allow overwriting"
        )
    folder.mkdir(parents=True, exist_ok=True)

    written: dict = {"timings": {}}
    tex_paths = {k: folder / f"{stem}_{k}.png" for k in images}
    if any(f in ("OBJ", "FBX") for f in formats):
        for key, img in images.items():
            _save_texture(img, tex_paths[key])
    for fmt in formats:
        t = time.perf_counter()
        path = folder / f"{stem}{EXTENSIONS[fmt]}"
        if fmt == "BLEND":
            if blend_whole_file:
                bpy.ops.wm.save_as_mainfile(
                    filepath=str(path), copy=True, compress=True, check_existing=False
                )
            else:
                _write_blend(coll, path)
            written[fmt] = [path]
        elif fmt == "GLB":
            bpy.ops.export_scene.gltf(
                filepath=str(path),
                export_format="GLB",
                collection=coll.name,
                use_selection=False,
                export_cameras=False,
                export_lights=False,
                export_yup=True,
                export_apply=True,
                export_image_format="AUTO",
                export_materials="EXPORT",
            )
            written[fmt] = [path]
        elif fmt == "OBJ":
            with _TexturesOnDisk(images, tex_paths):
                bpy.ops.wm.obj_export(
                    filepath=str(path),
                    collection=coll.name,
                    export_selected_objects=False,
                    forward_axis="NEGATIVE_Z",
                    up_axis="Y",
                    export_uv=True,
                    export_normals=True,
                    export_materials=True,
                    path_mode="STRIP",
                    apply_modifiers=True,
                )
            written[fmt] = [path, folder / f"{stem}.mtl", *tex_paths.values()]
        elif fmt == "FBX":
            with _TexturesOnDisk(images, tex_paths):
                bpy.ops.export_scene.fbx(
                    filepath=str(path),
                    collection=coll.name,
                    use_selection=False,
                    object_types={"MESH"},
                    axis_forward="-Z",
                    axis_up="Y",
                    path_mode="COPY",
                    embed_textures=True,
                    apply_unit_scale=True,
                    use_mesh_modifiers=True,
                )
            written[fmt] = [path, *tex_paths.values()]
        written["timings"][fmt] = time.perf_counter() - t
    for fmt in formats:
        missing = [str(p) for p in written[fmt] if not Path(p).is_file()]
        if missing:
            raise ExportError(f"the {fmt} exporter did not write {', '.join(missing)}")
    return written


def _write_blend(coll, path: Path) -> None:
    """A .blend with the collection (and everything it uses, images packed), ready to append or link."""
    blocks = {coll}
    for key in ("lap_world", "lap_rerender", "lap_photo_crop", "lap_mask_view"):
        value = coll.get(key)
        if value is not None:
            blocks.add(value)
    bpy.data.libraries.write(str(path), blocks, fake_user=True, compress=True)
