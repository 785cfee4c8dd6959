"""The paper's Table 2 comparisons, measured here with one short recipe for every row.

    python research/run_comparisons.py --out runs/compare --testset runs/testset [--stage1-steps 400]

Every row trains with the same data stream, the same seed and the same number of steps; rows that
differ only after stage 1 (filtered connection, attribute injection) branch from the full model's
stage-1 checkpoint, as the paper's stages allow.  Each run is resumable: run the script again and
it continues where it stopped.  It writes ``<out>/table.md`` and ``<out>/table.json``.
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
from pathlib import Path

from lap_model.config import Config, from_dict, to_dict
from lap_model.evaluate import evaluate
from lap_model.model import LAPModel
from lap_model.train import CHECKPOINT_NAME, CheckpointIO, train


def recipe(stage1: int, stage2: int, stage3: int, batch: int, ds_start: float, ds_end: float) -> dict:
    return {
        "model": {
            "loss": {"depth_supervision_start": ds_start, "depth_supervision_end": ds_end},
            "network": {"target_sizes": [64]},
        },
        "train": {
            "batch_identities": batch,
            "threads": 1,
            "log_every": 20,
            "sample_every": 100000,
            "checkpoint_every": 100,
            "stages": [
                {"name": "aggregate", "steps": stage1, "difficulty_start": 0.0, "difficulty_end": 1.0},
                {"name": "personalize", "steps": stage2, "difficulty_start": 0.5, "difficulty_end": 1.0},
                {"name": "joint", "steps": stage3, "difficulty_start": 1.0, "difficulty_end": 1.0},
            ],
        },
    }


def merge(base: dict, extra: dict) -> dict:
    out = json.loads(json.dumps(base))
    for k, v in extra.items():
        if isinstance(v, dict) and isinstance(out.get(k), dict):
            out[k] = merge(out[k], v)
        else:
            out[k] = v
    return out


# name -> (overrides, branch from the full model's stage-1 checkpoint?)
ROWS = {
    "LAP full": ({}, False),
    "Unsup3D-re": ({"train": {"single_image": True}}, False),
    "w/o curriculum": ({"train": {"curriculum": False}}, False),
    "w/o relaxed loss (RCL)": ({"model": {"loss": {"use_relaxed": False}}}, False),
    "w/o adaptive aggregation": ({"model": {"network": {"aggregation": "average"}}}, False),
    "w/o filtered connection": ({"model": {"network": {"filtered_connection": False}}}, True),
    "w/o attribute injection": ({"model": {"network": {"injection": "none"}}}, True),
    "LAP full, no depth guidance (paper-pure)": (
        {"model": {"loss": {"depth_supervision_start": 0.0, "depth_supervision_end": 0.0}}},
        False,
    ),
}
SET_SIZES = (1, 2, 4, 6)


def slug(name: str) -> str:
    return "".join(c if c.isalnum() else "_" for c in name.lower()).strip("_")


def run_row(name: str, base: dict, out: Path) -> tuple[Config, Path]:
    overrides, branch = ROWS[name]
    cfg = from_dict(merge(base, overrides))
    run_dir = out / slug(name)
    full_dir = out / slug("LAP full")
    if branch and not (run_dir / CHECKPOINT_NAME).exists():
        # start from the full model's stage-1 weights (stage 1 does not depend on these variants)
        stage1 = full_dir / "stage1.safetensors"
        run_dir.mkdir(parents=True, exist_ok=True)
        shutil.copy(stage1, run_dir / CHECKPOINT_NAME)
    train(cfg, run_dir, quiet=True)
    return cfg, run_dir


def load(cfg: Config, run_dir: Path) -> LAPModel:
    state, _, _, _ = CheckpointIO.load(run_dir / CHECKPOINT_NAME)
    model = LAPModel(cfg.model)
    model.load_state_dict(state)
    return model.eval()


def train_full_with_stage1_copy(base: dict, out: Path):
    """The full row, pausing after stage 1 to keep a copy for the branches."""
    cfg = from_dict(base)
    run_dir = out / slug("LAP full")
    stage1 = run_dir / "stage1.safetensors"
    if not stage1.exists():
        only1 = from_dict(merge(base, {"train": {"stages": [to_dict(cfg.train)["stages"][0]]}}))
        train(only1, run_dir, quiet=True)
        shutil.copy(run_dir / CHECKPOINT_NAME, stage1)
    train(cfg, run_dir, quiet=True)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--out", required=True)
    p.add_argument("--testset", required=True, help="a held-out set in the evaluation format")
    p.add_argument("--stage1-steps", type=int, default=300)
    p.add_argument("--stage2-steps", type=int, default=100)
    p.add_argument("--stage3-steps", type=int, default=60)
    p.add_argument("--batch", type=int, default=4)
    p.add_argument("--ds-start", type=float, default=1.0)
    p.add_argument("--ds-end", type=float, default=0.05)
    p.add_argument("--max-identities", type=int, default=None)
    p.add_argument("--rows", nargs="*", default=list(ROWS))
    args = p.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    base = recipe(
        args.stage1_steps, args.stage2_steps, args.stage3_steps, args.batch, args.ds_start, args.ds_end
    )
    (out / "recipe.json").write_text(json.dumps(base, indent=2))
    results = {}
    results_path = out / "table.json"
    if results_path.exists():
        results = json.loads(results_path.read_text())
    train_full_with_stage1_copy(base, out)
    for name in args.rows:
        cfg, run_dir = run_row(name, base, out)
        _, _, progress, _ = CheckpointIO.load(run_dir / CHECKPOINT_NAME)
        model = load(cfg, run_dir)
        sizes = SET_SIZES if name == "LAP full" else (1,)
        for k in sizes:
            key = name if k == 1 else f"{name}, {k} photos"
            res = evaluate(
                model,
                args.testset,
                n_photos=k,
                max_identities=args.max_identities,
                personalize=not cfg.train.single_image,
            )
            results[key] = {
                **res.as_dict(),
                "train_minutes": round(progress.seconds / 60, 1),
                "steps": progress.global_step,
            }
            print(
                f"{key:45s} SIDE {res.side[0]:.3f}±{res.side[1]:.3f}  MAD {res.mad[0]:.2f}±{res.mad[1]:.2f}  "
                f"SSIM {res.ssim[0]:.3f}",
                flush=True,
            )
            results_path.write_text(json.dumps(results, indent=2))
    write_table(results, out / "table.md")
    return 0


def write_table(results: dict, path: Path):
    lines = ["| method | SIDE (x1e-2) | MAD (deg) | SSIM | steps | train min |", "|---|---|---|---|---|---|"]
    for key, r in results.items():
        lines.append(
            f"| {key} | {r['side_x1e2'][0]:.3f} ± {r['side_x1e2'][1]:.3f} | {r['mad_deg'][0]:.2f} ± "
            f"{r['mad_deg'][1]:.2f} | {r['ssim'][0]:.3f} | {r['steps']} | {r['train_minutes']} |"
        )
    path.write_text("\n".join(lines) + "\n")


if __name__ == "__main__":
    sys.exit(main())
