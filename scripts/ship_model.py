"""Ship a trained run as the default model: float16 safetensors stamped with its config, the package
version, the training recipe and a sha256, recorded in the weights registry.

    python scripts/ship_model.py runs/ship --overwrite
    python scripts/ship_model.py runs/c --after runs/a --after runs/b --overwrite   # c grafted from b from a

``--after``: the runs this one continues (``scripts/graft_run.py``), oldest first; their recipes go
into the file's ``lineage`` and their steps and minutes into the totals.  ``--after-shipped FILE``: the
run was grafted from a shipped weights file instead (as ``lap-default`` itself); that file's lineage
and its own run come first.  ``--model-id`` ships under another id (its own file, via ``--out``).

Float16 halves the file (about 19 MB for the default width); `load_model` casts back to float32.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
from pathlib import Path

import torch

from lap_model.train import CHECKPOINT_NAME, CheckpointIO
from lap_model.weights import (
    DEFAULT_MODEL_ID,
    DEFAULT_WEIGHTS_PATH,
    register_model,
    save_model_file,
)


def describe_hardware() -> str:
    """This machine, as the registry records where a model was trained: CPU, core count and GPU (if any)."""
    cpu = platform.processor() or platform.machine()
    cores = os.cpu_count() or 0
    gpu = torch.cuda.get_device_name(0) if torch.cuda.is_available() else "no GPU"
    return f"{cpu}, {cores} CPU cores, {gpu}"


def keep_refiners(state: dict, config: dict, sizes: list[int]) -> tuple[dict, dict]:
    """Drop the attribute refiners of other sizes (a run that trained only at 64 px leaves its 128 and
    256 px refiners at their identity initialisation: shipping them would only cost time and bytes)."""
    drop = [s for s in config["model"]["network"]["target_sizes"] if s not in sizes]
    prefixes = tuple(f"{kind}_refiners.{s}." for s in drop for kind in ("albedo", "depth"))
    config = json.loads(json.dumps(config))
    config["model"]["network"]["target_sizes"] = sizes
    return {k: v for k, v in state.items() if not k.startswith(prefixes)}, config


def lineage_entry(run: Path) -> dict:
    """An earlier run's recipe (its train config and where its checkpoint stopped)."""
    _, _, progress, meta = CheckpointIO.load(run / CHECKPOINT_NAME)
    config = json.loads(meta["config"])
    return {"run": run.name, "run_config": config["train"], "loss": config["model"]["loss"],
            "landmark_prior": config["model"].get("landmark_prior"), "progress": progress.__dict__,
            "train_minutes": round(progress.seconds / 60, 1)}  # fmt: skip


def shipped_lineage(path: Path, name: str) -> list[dict]:
    """The lineage a weights file records, then that file's own run (named ``name``), oldest first."""
    from lap_model.weights import load_model_file

    _, meta = load_model_file(path)
    recipe = meta.recipe
    own = {"run": name, "run_config": recipe["run_config"], "loss": meta.config["loss"],
           "landmark_prior": meta.config.get("landmark_prior"), "progress": recipe["progress"],
           "train_minutes": recipe["train_minutes"], "synthetic": recipe.get("synthetic")}  # fmt: skip
    return [*recipe["lineage"], own]


def data_note(synthetic: dict) -> str:
    """What the run trained on, from its synthetic config."""
    canonical = "lap_model.data.synthetic (MediaPipe canonical mesh, Apache-2.0; procedural albedo)"
    ict = "lap_model.data.ict (ICT-FaceKit identity and expression models, MIT)"
    generator = synthetic.get("generator", "canonical")
    mixed = f"{canonical} and {ict}, {synthetic.get('ict_fraction', 0.5):.0%} ICT"
    which = {"canonical": canonical, "ict": ict, "mixed": mixed}[generator]
    return f"synthetic collections from {which}; no real photos, no BFM"


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("run", help="a lap-train run folder")
    p.add_argument("--out", default=str(DEFAULT_WEIGHTS_PATH))
    p.add_argument("--overwrite", action="store_true")
    p.add_argument(
        "--hardware", default=None, help="where the run trained (default: this machine, detected)"
    )
    p.add_argument(
        "--target-sizes", default=None,
        help="keep only these attribute refiners (e.g. 64): sizes above serve by upsampling the largest",
    )  # fmt: skip
    p.add_argument("--after", action="append", default=[], metavar="RUN",
                   help="a run this one was grafted from, oldest first (repeatable)")  # fmt: skip
    p.add_argument("--after-shipped", default=None, metavar="FILE",
                   help="a shipped weights file this run was grafted from (its lineage first)")  # fmt: skip
    p.add_argument("--after-shipped-name", default="shipped", help="the name of that file's own run")
    p.add_argument("--model-id", default=DEFAULT_MODEL_ID)
    p.add_argument("--description", default=None, help="the registry line (default: steps, minutes)")
    args = p.parse_args()
    args.hardware = args.hardware or describe_hardware()
    run = Path(args.run)
    state, _, progress, meta = CheckpointIO.load(run / CHECKPOINT_NAME)
    config = json.loads(meta["config"])
    if args.target_sizes:
        state, config = keep_refiners(state, config, [int(v) for v in args.target_sizes.split(",")])
    half = {k: (v.half() if v.is_floating_point() else v) for k, v in state.items()}
    recipe = {
        "run_config": config["train"],
        "synthetic": config["synthetic"],
        "progress": progress.__dict__,
        "train_minutes": round(progress.seconds / 60, 1),
        "hardware": args.hardware,
        "data": data_note(config["synthetic"]),
        "stored_dtype": "float16",
        "lineage": ([] if args.after_shipped is None else
                    shipped_lineage(Path(args.after_shipped), args.after_shipped_name))
        + [lineage_entry(Path(r)) for r in args.after],
    }  # fmt: skip
    steps = progress.global_step + sum(e["progress"]["global_step"] for e in recipe["lineage"])
    earlier = sum(e["train_minutes"] for e in recipe["lineage"])
    recipe["total_minutes"] = round(recipe["train_minutes"] + earlier, 1)
    sha = save_model_file(
        args.out, half, config["model"], recipe=recipe, model_id=args.model_id, overwrite=args.overwrite
    )
    description = args.description or (
        f"LAP Face default (nf={config['model']['network']['nf']}), {steps} steps, "
        f"{recipe['total_minutes']} min on {args.hardware}"
    )
    entry = register_model(args.model_id, args.out, description)
    size = Path(args.out).stat().st_size / 2**20
    print(f"shipped {args.out} ({size:.1f} MiB, sha256 {sha[:16]}...) as {entry.model_id}")
    return 0


if __name__ == "__main__":
    torch.set_num_threads(1)
    sys.exit(main())
