"""Batch: a folder of photos -> per person a .blend (packed), .glb, .obj + .mtl + textures, .fbx, a report.

One entry, the same in both hosts:

    python -m lap_blender_addon.batch PHOTOS OUT [options]            (Python with the bpy module)
    blender -b --python-expr "import sys; sys.path.insert(0, '/path/to/lap-face'); \
        import lap_blender_addon.batch as b; b.main(['PHOTOS', 'OUT'])"                  (a checkout)
    blender -b --python-expr "import bl_ext.user_default.lap_face.batch as b; b.main(['PHOTOS', 'OUT'])"
                                                                        (the installed extension)

PHOTOS holds one sub-folder per person (all its photos are one collection, the first in name order is
the target) and/or loose photos, each a person of its own.  OUT gets ``OUT/<person>/<person>.*`` and
``OUT/report.json`` + ``OUT/report.csv`` (per person: status, photos, errors, warnings, seconds per
stage; report.json also lists every file that was skipped, with why).  Photos are the files lap_model
reads (``lap_model.photo_files``); anything else (another format, a hidden file, a named pipe or a
device, which are never opened) is skipped and listed.  A bad photo is reported and left out; a person
with no usable photo fails; the run goes on.
Nothing is overwritten without ``--overwrite``: every output is checked before the first is written.
Exit status: 0 when every photo of every person succeeded, 1 when something failed, 2 for bad usage.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from dataclasses import dataclass, replace
from pathlib import Path
from typing import TYPE_CHECKING

from .batch_report import summary_of, write_reports
from .paths import photo_extensions, photo_problem

if TYPE_CHECKING:
    from . import api

STAGES = (
    "load model",
    "load photos",
    "detect",
    "model",
    "mesh",
    "scene build",
    "export BLEND",
    "export GLB",
    "export OBJ",
    "export FBX",
)
EXIT_OK, EXIT_FAILED, EXIT_USAGE = 0, 1, 2
FORMATS = ("BLEND", "GLB", "OBJ", "FBX")


class _UsageError(Exception):
    """Bad usage found before anything is written; the message is printed after ``error:``."""


@dataclass(frozen=True)
class BatchSettings:
    """What every person of one batch is reconstructed and written with."""

    out: Path
    formats: tuple[str, ...]
    overwrite: bool
    request: api.Request  # every field but the person's photos and name


def _skip_reason(path: Path) -> str | None:
    """Why ``path`` is not a photo of this batch (by ``stat`` and name only); None for a photo."""
    return "a hidden file" if path.name.startswith(".") else photo_problem(path)


def _photos_in(paths, skipped: list[tuple[Path, str]]) -> list[Path]:
    """The photos among ``paths``, in name order; every other one goes into ``skipped`` with why."""
    photos = []
    for path in sorted(paths):
        reason = _skip_reason(path)
        if reason:
            skipped.append((path, reason))
        else:
            photos.append(path)
    return photos


def find_people(folder: Path, skipped: list[tuple[Path, str]] | None = None) -> list[tuple[str, list[Path]]]:
    """[(person, photos)] in name order: each sub-folder with photos, then each loose photo.  Every file
    that is not taken is appended to ``skipped`` as (path, reason)."""
    skipped = [] if skipped is None else skipped
    subs = sorted(p for p in folder.iterdir() if p.is_dir() and not p.name.startswith("."))
    people = []
    for sub in subs:
        photos = _photos_in(sub.iterdir(), skipped)
        if photos:
            people.append((sub.name, photos))
    taken = {name for name, _ in people}
    loose = [p for p in folder.iterdir() if p not in subs and not (p.name.startswith(".") and p.is_dir())]
    for photo in _photos_in(loose, skipped):
        name = photo.stem
        while name in taken:
            name += "_"
        taken.add(name)
        people.append((name, [photo]))
    return people


def parser() -> argparse.ArgumentParser:
    """The batch's command line: its own flags, then those it shares with ``lap-reconstruct``."""
    from lap_model.flags import add_reconstruct_flags

    p = argparse.ArgumentParser(
        prog="python -m lap_blender_addon.batch",
        description="Reconstruct a folder of photos (one sub-folder per person, or loose single photos) "
        "into Blender scenes and face assets.",
    )
    p.add_argument("photos", help="folder of photos: one sub-folder per person and/or loose photos")
    p.add_argument("output", help="folder for the results (created)")
    p.add_argument("--overwrite", action="store_true", help="replace existing outputs")
    p.add_argument("--formats", default="blend,glb,obj,fbx", help="comma-separated: blend,glb,obj,fbx")
    p.add_argument("--density", default="FULL", choices=("FULL", "HALF", "QUARTER"))
    p.add_argument("--depth-scale", type=float, default=1.0)
    p.add_argument("--normal-map", action="store_true", help="add a tangent-space normal map")
    add_reconstruct_flags(p)  # the flags lap-reconstruct has too (lap_model.flags)
    return p


def _outputs(out: Path, person: str, formats: list[str], normal_map: bool, asset: str = "face") -> list[Path]:
    from .export import planned_files

    return planned_files(out / person, person, formats, has_normal=normal_map, has_head=asset == "both",
                         has_eyes=asset != "face")  # fmt: skip


def run(argv: list[str] | None = None) -> int:
    """Run a batch; returns the exit status (see the module docstring)."""
    try:
        args = parser().parse_args(argv)
    except SystemExit as e:  # argparse exits on bad usage / --help
        return EXIT_OK if e.code in (0, None) else EXIT_USAGE
    skipped: list[tuple[Path, str]] = []
    try:
        formats, people = _plan(args, skipped)
    except _UsageError as e:
        print(f"error: {e}", file=sys.stderr)
        return EXIT_USAGE
    settings = settings_of(args, formats)
    settings.out.mkdir(parents=True, exist_ok=True)
    for path, reason in skipped:
        print(f"[lap batch] skipped {path}: {reason}", flush=True)
    t_run = time.perf_counter()
    rows = []
    for person, photos in people:
        print(f"[lap batch] {person}: {len(photos)} photo(s)", flush=True)
        row = _person(person, photos, settings)
        rows.append(row)
        errors = f" ({'; '.join(row['errors'])})" if row["errors"] else ""
        print(f"[lap batch] {person}: {row['status']}{errors}", flush=True)
    summary = summary_of(args, rows, skipped, time.perf_counter() - t_run)
    write_reports(settings.out, summary, rows, STAGES)
    print(
        f"[lap batch] {summary['succeeded']} ok, {summary['partial']} partial, {summary['failed']} failed, "
        f"{len(skipped)} file(s) skipped; report: {settings.out / 'report.json'}",
        flush=True,
    )
    return EXIT_OK if summary["succeeded"] == len(rows) else EXIT_FAILED


def _plan(args, skipped: list) -> tuple[tuple[str, ...], list[tuple[str, list[Path]]]]:
    """(formats, people) of a valid call, the files not taken into ``skipped``; :class:`_UsageError`
    before anything is written otherwise."""
    src, out = Path(args.photos), Path(args.output)
    formats = tuple(f.strip().upper() for f in args.formats.split(",") if f.strip())
    if not formats or any(f not in FORMATS for f in formats):
        raise _UsageError(f"--formats takes blend, glb, obj, fbx; got {args.formats!r}")
    _check_flags(args)
    if not src.is_dir():
        raise _UsageError(f"{src} is not a folder of photos")
    people = find_people(src, skipped)
    if not people:
        other = f" ({len(skipped)} other file(s), e.g. {skipped[0][0]}: {skipped[0][1]})" if skipped else ""
        raise _UsageError(f"no photos ({', '.join(photo_extensions())}) in {src} or its sub-folders{other}")
    reports = [out / "report.json", out / "report.csv"]
    asset = getattr(args, "asset", "face")  # a head brings its eye texture, beside the relief its atlas too
    planned = [p for person, _ in people for p in _outputs(out, person, formats, args.normal_map, asset)]
    planned += reports
    existing = [str(p) for p in planned if p.exists()]
    if existing and not args.overwrite:
        raise _UsageError(
            f"not overwriting {len(existing)} existing file(s), e.g. {existing[0]}; "
            f"pass --overwrite or choose another output folder"
        )
    return formats, people


def _check_flags(args) -> None:
    """:class:`_UsageError` naming a shared flag the model would refuse (``lap-reconstruct``'s check)."""
    from lap_model.flags import flag_problem

    message = flag_problem(args)
    if message:
        raise _UsageError(message)


def settings_of(args, formats: tuple[str, ...]) -> BatchSettings:
    """What every person of the batch is reconstructed and written with, from its parsed flags."""
    from lap_model.flags import options_from_flags

    from . import api
    from .properties import DENSITY_STEPS

    # set_camera and set_world keep their defaults: each person's file gets its own camera and world
    request = api.Request(
        photos=(), options=options_from_flags(args), step=DENSITY_STEPS[args.density],
        depth_scale=args.depth_scale, weights_path=args.weights, normal_map=args.normal_map, asset=args.asset,
        head_detail=args.head_detail,
    )  # fmt: skip
    return BatchSettings(Path(args.output), formats, bool(args.overwrite), request)


def _person(person: str, photos: list[Path], settings: BatchSettings) -> dict:
    """One person's reconstruction, scene, exports and check, as a report row (never raises)."""
    row = {
        "person": person,
        "photos": [str(p) for p in photos],
        "used_photos": [],
        "status": "failed",
        "errors": [],
        "warnings": [],
        "weights": {},
        "outputs": [],
        "timings": {},
    }
    request = replace(settings.request, photos=tuple(str(p) for p in photos), name=person)
    computed, spent = _compute(request, row["errors"])
    row["timings"] = {k: round(v, 4) for k, v in spent.items()}
    if computed is None:
        return row
    try:
        coll, written = _build_and_export(computed, person, settings)
    except Exception as e:
        row["errors"].append(f"{type(e).__name__}: {e}")
        return row
    timings = dict(spent)
    timings["scene build"] = computed.timings.get("scene build", 0.0)
    timings.update({f"export {k}": v for k, v in written["timings"].items()})
    rec = computed.reconstruction
    row["check"] = _render_check(coll)
    row.update(
        used_photos=list(computed.request.photos),
        status="ok" if not row["errors"] else "partial",
        warnings=list(rec.warnings),
        weights={
            p: round(float(w), 4) for p, w in zip(computed.request.photos, rec.photo_weights, strict=False)
        },
        outputs=sorted({str(p) for k, v in written.items() if k != "timings" for p in v}),
        timings={k: round(v, 4) for k, v in timings.items()},
        model=f"{rec.model_id} {rec.model_version}",
    )
    return row


def _compute(request, errors: list[str]):
    """(computed or None, seconds per stage over every attempt): a bad photo is dropped and the others
    tried again; any other failure ends this person.  Each failure's message goes into ``errors``."""
    from lap_model.errors import LapError, PhotoError

    from . import api

    remaining = list(request.photos)
    spent: dict[str, float] = {}
    while remaining:
        attempt: dict[str, float] = {}
        try:
            return api.compute(replace(request, photos=tuple(remaining)), timings=attempt), spent
        except PhotoError as e:  # drop the bad photo, try the others
            errors.append(str(e))
            bad = os.path.abspath(e.path)
            kept = [p for p in remaining if os.path.abspath(p) != bad]
            if len(kept) == len(remaining):  # the error names no photo of ours: give up on this person
                break
            remaining = kept
        except LapError as e:
            errors.append(str(e))
            break
        except Exception as e:  # keep going with the other people
            errors.append(f"internal error: {type(e).__name__}: {e}")
            break
        finally:
            for k, v in attempt.items():
                spent[k] = spent.get(k, 0.0) + v
    return None, spent


def _build_and_export(computed, person: str, settings: BatchSettings):
    """The person's scene in a fresh file (Cycles, for the check), and its files.  Returns
    (collection, what ``export.export_collection`` wrote)."""
    import bpy

    from . import api, export

    bpy.ops.wm.read_homefile(use_empty=True)
    scene = bpy.context.scene
    scene.render.engine = "CYCLES"
    coll = api.build(computed, scene)
    written = export.export_collection(
        coll, settings.out / person, list(settings.formats), stem=person, overwrite=settings.overwrite,
        blend_whole_file=True,
    )  # fmt: skip
    return coll, written


def _render_check(coll) -> dict:
    """The re-render check (Cycles from the placed camera) against the photo and the model's rendering."""
    from . import render_check

    try:
        result = render_check.check(coll, samples=render_check.DEFAULT_SAMPLES)
    except Exception as e:  # the report says why; the person's outputs are already written
        return {"error": f"{type(e).__name__}: {e}"}
    return {
        "ssim_photo": round(result.ssim_photo, 4),
        "psnr_photo": round(result.psnr_photo, 2),
        "ssim_model": round(result.ssim_rerender, 4),
        "psnr_model": round(result.psnr_rerender, 2),
        "passed": bool(result.passed),
        "seconds": round(result.seconds, 3),
    }


def main(argv: list[str] | None = None) -> None:
    """Run and exit with the batch's status (what ``blender -b --python-expr`` and ``python -m`` need)."""
    code = run(argv)
    sys.stdout.flush()
    sys.exit(code)


if __name__ == "__main__":
    main()
