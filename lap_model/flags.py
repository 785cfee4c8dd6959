"""The command-line flags ``lap-reconstruct`` and the Blender batch share, defined once: the same names,
the same defaults (:class:`~lap_model.config.ReconstructOptions`) and the same checks.

    add_reconstruct_flags(parser)          # --resolution ... --device
    problem = flag_problem(args)           # the first bad flag's message, or None
    options = options_from_flags(args)     # -> ReconstructOptions

argparse and the config only: a command's ``--help`` imports no model.
"""

from __future__ import annotations

import argparse

from .config import SUPPORTED_TARGET_SIZES, ReconstructOptions

DEFAULTS = ReconstructOptions()
ASSETS = ("face", "head", "both")
HEAD_DETAILS = ("full", "low")  # lap_model.head.lod.DETAILS (the flags import no model)


def add_reconstruct_flags(parser: argparse.ArgumentParser) -> argparse.ArgumentParser:
    """Add the shared flags to ``parser`` (returned, for chaining)."""
    add = parser.add_argument
    add("--resolution", "-r", type=int, default=DEFAULTS.resolution, choices=SUPPORTED_TARGET_SIZES,
        help=f"side of the depth and albedo maps (default {DEFAULTS.resolution})")
    add("--no-detect", action="store_true", help="the photos are already face crops: use their centre square")
    add("--refine-steps", type=int, default=DEFAULTS.refine_steps, metavar="K",
        help="fine-tune on the photos for K steps first")
    add("--no-collection-fit", action="store_true",
        help="do not fit the face to every photo after the model (done from 3 photos on)")
    add("--texture", default=DEFAULTS.texture, choices=("photos", "model"),
        help="the albedo from the photos (default) or the network's own albedo")
    add("--texture-size", type=int, default=DEFAULTS.texture_size, metavar="T",
        help=f"the albedo texture's side in pixels, 16 to 2048 (default {DEFAULTS.texture_size})")
    add("--texture-denoise", type=float, default=DEFAULTS.texture_denoise, metavar="S",
        help="how hard each photo's sensor noise is kept out of the texture, 0 to 8 (0 keeps the grain; "
        "default 2, in units of the noise each photo shows)")
    add("--asset", default="face", choices=ASSETS,
        help="the face relief (default), the full head (ARKit shape keys; docs/head.md) or both")
    add("--head-detail", default="full", choices=HEAD_DETAILS,
        help="the head's level of detail: full (24,591 vertices, default) or low (8,502, the same sub-mesh "
        "for every person)")
    add("--weights", metavar="PATH", default=None, help="a weights file (default: the shipped model)")
    add("--device", default=DEFAULTS.device, help=f"torch device: cpu, cuda, mps (default {DEFAULTS.device})")
    return parser  # fmt: skip


def flag_problem(args: argparse.Namespace) -> str | None:
    """The message naming the first shared flag the model would refuse, or None when all are valid."""
    from .phototexture import texture_flag_error

    if args.refine_steps < 0:
        return f"--refine-steps must be 0 or more, not {args.refine_steps}"
    return texture_flag_error(args.texture_size, args.texture_denoise)


def options_from_flags(args: argparse.Namespace) -> ReconstructOptions:
    """The :class:`ReconstructOptions` the shared flags ask for."""
    return ReconstructOptions(
        resolution=args.resolution, detect=not args.no_detect, refine_steps=args.refine_steps,
        collection_fit=not args.no_collection_fit, texture=args.texture, texture_size=args.texture_size,
        texture_denoise=args.texture_denoise, device=args.device,
    )  # fmt: skip
