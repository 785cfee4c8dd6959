"""The runtime's command line, ``lap-reconstruct``.  Each ``<name>_main(argv=None) -> int`` is one console
script and imports what it needs inside itself, so ``--help`` pays for no model.
``python -m lap_model.cli <name> ...`` dispatches to ``<name>_main``.  Training's and evaluation's
console scripts (``lap-train``, ``lap-eval``) are ``lap_model.train.main`` and ``lap_model.evaluate.main``,
beside the code they drive: the runtime imports neither.

Errors reach the user as one line, ``error: <file>: <problem>``, never as a traceback (set
``LAP_DEBUG=1`` to see one).
"""

from __future__ import annotations

import argparse
import os
import sys

EXIT_OK, EXIT_SOME_FAILED, EXIT_USAGE = 0, 1, 2


class ProgressBar:
    """A reconstruction's ``progress(fraction, message)`` callback drawn as a tqdm bar on stderr."""

    def __init__(self, stream=None, enabled: bool = True):
        from tqdm import tqdm

        self.bar = tqdm(
            total=100, file=stream or sys.stderr, disable=not enabled, leave=True,
            bar_format="{percentage:3.0f}% {desc} |{bar}| {elapsed}",
        )  # fmt: skip

    def __call__(self, fraction: float, message: str) -> None:
        self.bar.set_description_str(message, refresh=False)
        self.bar.update(max(0.0, min(fraction, 1.0) * 100 - self.bar.n))
        if fraction >= 1.0:
            self.bar.close()


def _error(message: str) -> None:
    print(f"error: {message}", file=sys.stderr)


def _run_guarded(run, args) -> int:
    """Run a command, turning every failure into one line on stderr and an exit status."""
    from .errors import LapError

    try:
        return run(args)
    except LapError as exc:
        _error(str(exc))
    except KeyboardInterrupt:
        _error("interrupted")
        return 130
    except Exception as exc:  # noqa: BLE001 - the user gets one line, not a traceback
        if os.environ.get("LAP_DEBUG"):
            raise
        _error(f"internal error ({type(exc).__name__}: {exc}); rerun with LAP_DEBUG=1 for the traceback")
    return EXIT_USAGE


# ---------------------------------------------------------------------------------------------------
# lap-reconstruct


def reconstruct_parser() -> argparse.ArgumentParser:
    """``lap-reconstruct``'s parser."""
    from .flags import add_reconstruct_flags

    parser = argparse.ArgumentParser(
        prog="lap-reconstruct",
        description="Reconstruct a textured 3D face from photos of one person. All photos form one "
        "collection (aggregated into one face); each is then the target in turn and gets its own "
        "folder DIR/<photo stem>/ with mesh.obj, mesh.mtl, albedo.png, normal.png, depth.png, "
        "depth_view.npy, depth_canonical.npy and params.json.",
    )
    parser.add_argument("photos", nargs="+", metavar="PHOTO", help="photos of the same person")
    parser.add_argument("--output", "-o", required=True, metavar="DIR", help="folder for the results")
    add_reconstruct_flags(parser)  # the flags shared with the Blender batch (lap_model.flags)
    parser.add_argument("--overwrite", action="store_true", help="replace existing result files")
    parser.add_argument("--face-width", type=float, default=0.2, help="mesh width of the face in metres")
    parser.add_argument("--quiet", "-q", action="store_true", help="no progress bar")
    return parser


def _reconstruct_run(args) -> int:
    from pathlib import Path

    skipped: dict[int, str] = {}  # argument index -> why, each printed as it is found
    unopened = _refuse_non_photos(args.photos, skipped)  # first, before PyTorch is imported (seconds)

    from .errors import LapError
    from .export import asset_folder_names
    from .flags import options_from_flags
    from .reconstruct import load_model, reconstruct_all

    _check_options(args)
    output = Path(args.output)
    if output.exists() and not output.is_dir():
        raise LapError(f"{output}: exists and is not a folder")
    folders = [output / name for name in asset_folder_names(args.photos)]
    _refuse_clashes(args, folders, unopened, skipped)
    if len(skipped) == len(args.photos):
        return _finish(args.photos, skipped)

    bar = ProgressBar(enabled=not args.quiet)
    bar(0.0, "loading the model")
    loaded = load_model(args.weights, device=args.device)
    prepared, kept = _prepare_photos(args, unopened, skipped)  # kept[j]: prepared[j]'s argument index
    targets = [j for j, i in enumerate(kept) if i not in skipped]
    if not targets:
        return _finish(args.photos, skipped)

    results = reconstruct_all(prepared, options_from_flags(args), model=loaded, progress=bar, targets=targets)
    for rec in results:
        i = kept[rec.target_index]
        for warning in rec.crops[rec.target_index].warnings:
            print(f"warning: {warning}", file=sys.stderr)
        try:
            _write_outputs(rec, folders[i], args)
            print(f"{args.photos[i]} -> {folders[i]}/")
        except (LapError, OSError) as exc:
            _skip(skipped, i, str(exc))
    return _finish(args.photos, skipped)


def _skip(skipped: dict[int, str], index: int, message: str) -> None:
    skipped[index] = message
    _error(message)


def _refuse_non_photos(photos: list[str], skipped: dict[int, str]) -> set[int]:
    """Skip what is not a photo file, judged by ``stat`` and the name (a pipe is never opened, nothing
    heavy is imported); returns their indices."""
    from .photo_files import file_problem

    for i, photo in enumerate(photos):
        problem = file_problem(photo)
        if problem:
            _skip(skipped, i, f"{photo}: {problem}")
    return set(skipped)


def _refuse_clashes(args, folders, unopened: set[int], skipped: dict[int, str]) -> None:
    """Skip, as targets, the photos whose outputs are in the way (without --overwrite)."""
    for i, (photo, folder) in enumerate(zip(args.photos, folders, strict=True)):
        clashes = _clashes(folder, args.asset)
        if i not in unopened and clashes and not args.overwrite:
            _skip(skipped, i, f"{clashes[0]}: already exists (use --overwrite to replace); skipping {photo}")


def _prepare_photos(args, unopened: set[int], skipped: dict[int, str]):
    """(prepared photos, their argument indices): every photo that loads and shows a face; those whose
    outputs are in the way too (they still join the collection, as sources)."""
    from .errors import LapError
    from .reconstruct import prepare_photo

    prepared, kept = [], []
    for i, photo in enumerate(args.photos):
        if i in unopened:
            continue
        try:
            prepared.append(prepare_photo(photo, args.resolution, detect=not args.no_detect, index=i))
            kept.append(i)
        except LapError as exc:
            if i not in skipped:  # one line per photo
                _skip(skipped, i, str(exc))
    return prepared, kept


def _finish(photos: list[str], skipped: dict[int, str]) -> int:
    """The closing summary: every skipped photo again, with its reason; the exit status."""
    if not skipped:
        return EXIT_OK
    if len(skipped) == len(photos):
        _error("no photo could be reconstructed")
    print(f"skipped {len(skipped)} of {len(photos)} photo(s):", file=sys.stderr)
    for i in sorted(skipped):
        print(f"  {skipped[i]}", file=sys.stderr)
    return EXIT_SOME_FAILED


def _clashes(folder, asset: str) -> list:
    """The files of ``asset`` that already exist in ``folder``."""
    from .export import existing_outputs
    from .head.export import existing_head_outputs

    return (existing_outputs(folder) if asset != "head" else []) + (
        existing_head_outputs(folder) if asset != "face" else [])  # fmt: skip


def _write_outputs(rec, folder, args) -> None:
    """The face relief's asset files and/or the full head's (``--asset``), overlaid in one frame."""

    from .export import asset_pivot, write_asset
    from .mesh import depth_to_mesh, face_mesh

    if args.asset != "head":
        write_asset(rec, folder, overwrite=args.overwrite, face_width=args.face_width)
    if args.asset != "face":
        from .head.build import build_head
        from .head.export import write_head
        from .head.lod import at_detail

        width = args.face_width
        relief = (face_mesh(rec.depth, rec.fov_deg, rec.face_mask, face_width=width)
                  if rec.face_mask is not None else depth_to_mesh(rec.depth, rec.fov_deg, face_width=width))
        head = at_detail(build_head(rec, relief.scale), args.head_detail)
        write_head(head, folder, overwrite=args.overwrite, pivot=asset_pivot(rec, relief.scale))


def _check_options(args) -> None:
    """LapError naming the first bad option (before the model and the photos are loaded)."""
    from .errors import LapError
    from .flags import flag_problem

    message = flag_problem(args) or (f"--face-width must be positive, not {args.face_width}"
                                     if args.face_width <= 0 else None)  # fmt: skip
    if message:
        raise LapError(message)


def reconstruct_main(argv: list[str] | None = None) -> int:
    """``lap-reconstruct PHOTO... --output DIR [--resolution R] [--no-detect] [--refine-steps K]
    [--overwrite] [--weights PATH] [--texture photos|model] [--texture-size T] [--texture-denoise S]
    [--asset face|head|both]``.  Exit status 0 only when every photo succeeded."""
    args = reconstruct_parser().parse_args(argv)
    return _run_guarded(_reconstruct_run, args)


# ---------------------------------------------------------------------------------------------------
# python -m lap_model.cli <command> ...


def _commands() -> dict:
    return {
        name[: -len("_main")]: fn for name, fn in globals().items() if name.endswith("_main") and callable(fn)
    }


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    commands = _commands()
    if not argv or argv[0] not in commands:
        print(f"usage: python -m lap_model.cli {{{','.join(sorted(commands))}}} ...", file=sys.stderr)
        return EXIT_USAGE
    return commands[argv[0]](argv[1:])


if __name__ == "__main__":
    sys.exit(main())
