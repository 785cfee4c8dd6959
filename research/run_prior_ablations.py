"""Issue 9's ablations: LAP on the landmark prior, each part taken away, one short recipe for every row.

    python scripts/make_testset.py runs/testset
    python research/run_prior_ablations.py --out runs/prior_ablations --testset runs/testset/synthetic_heldout

Every row trains with the same data stream, seed and number of steps (``--stage1-steps`` of
aggregation, then ``--stage2-steps`` joint); the rows that differ only after stage 1 branch from the
full row's stage-1 checkpoint.  Then every row, with MediaPipe's face mesh alone and the landmark
prior alone, is scored in one :func:`lap_model.compare.compare` call: on the same targets and the
same pixels, each row's coverage beside it.  Resumable.  Writes ``<out>/table.md`` and ``table.json``.
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
from pathlib import Path

from run_comparisons import merge, slug  # beside this file, so on sys.path when it runs

from lap_model.compare import (
    MediaPipeRow,
    ModelRow,
    PriorRow,
    compare,
    format_table,
    targets_from_evalset,
)
from lap_model.config import from_dict, to_dict
from lap_model.model import LAPModel
from lap_model.train import CHECKPOINT_NAME, CheckpointIO, train

ROOT = Path(__file__).resolve().parents[1]

# name -> (overrides, branch from the full row's stage-1 checkpoint?)
ROWS = {
    "LAP full (landmark prior)": ({}, False),
    "w/o the view prior (view net alone)": ({"model": {"landmark_prior": {"view": False}}}, False),
    "w/o adaptive aggregation": ({"model": {"network": {"aggregation": "average"}}}, False),
    "w/o curriculum": ({"train": {"curriculum": False}}, False),
    "w/o relaxed loss (RCL)": ({"model": {"loss": {"use_relaxed": False}}}, False),
    "w/o filtered connection": ({"model": {"network": {"filtered_connection": False}}}, True),
    "w/o attribute injection": ({"model": {"network": {"injection": "none"}}}, True),
    "LAP without the prior (same recipe)": ({"model": {"prior": "none"}}, False),
}


def recipe(stage1: int, stage2: int, batch: int) -> dict:
    """configs/ship_prior.json's losses, a short schedule, 64 px targets only."""
    ship = json.loads((ROOT / "configs" / "ship_prior.json").read_text())
    return {
        "model": {**ship["model"], "network": {"target_sizes": [64]}},
        "train": {
            "batch_identities": batch, "threads": 2, "log_every": 20, "sample_every": 100000,
            "checkpoint_every": 50, "pool_initial": 16,
            "stages": [
                {"name": "aggregate", "steps": stage1, "lr": 2e-4, "difficulty_start": 0.0,
                 "difficulty_end": 1.0},
                {"name": "joint", "steps": stage2, "lr": 1e-4, "difficulty_start": 0.4,
                 "difficulty_end": 1.0},
            ],
        },
    }  # fmt: skip


def train_row(name: str, base: dict, out: Path):
    overrides, branch = ROWS[name]
    cfg = from_dict(merge(base, overrides))
    run_dir = out / slug(name)
    full = out / slug("LAP full (landmark prior)")
    if name == "LAP full (landmark prior)" and not (full / "stage1.safetensors").exists():
        only1 = from_dict(merge(base, {"train": {"stages": [to_dict(cfg.train)["stages"][0]]}}))
        train(only1, full, quiet=True)
        shutil.copy(full / CHECKPOINT_NAME, full / "stage1.safetensors")
    if branch and not (run_dir / CHECKPOINT_NAME).exists():
        run_dir.mkdir(parents=True, exist_ok=True)
        shutil.copy(full / "stage1.safetensors", run_dir / CHECKPOINT_NAME)
    train(cfg, run_dir, quiet=True)
    state, _, progress, _ = CheckpointIO.load(run_dir / CHECKPOINT_NAME)
    model = LAPModel(cfg.model)
    model.load_state_dict(state)
    return model.eval(), progress


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--out", required=True)
    p.add_argument("--testset", required=True)
    p.add_argument("--stage1-steps", type=int, default=150)
    p.add_argument("--stage2-steps", type=int, default=80)
    p.add_argument("--batch", type=int, default=4)
    p.add_argument("--max-identities", type=int, default=None)
    p.add_argument("--rows", nargs="*", default=list(ROWS))
    args = p.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    base = recipe(args.stage1_steps, args.stage2_steps, args.batch)
    (out / "recipe.json").write_text(json.dumps(base, indent=2))
    rows, minutes = [MediaPipeRow(), PriorRow(1)], {}
    for name in ["LAP full (landmark prior)"] + [r for r in args.rows if r != "LAP full (landmark prior)"]:
        model, progress = train_row(name, base, out)
        rows.append(ModelRow(model, name, 1))
        minutes[name] = round(progress.seconds / 60, 1)
        print(f"trained {name}: {progress.global_step} steps, {minutes[name]} min", flush=True)
    rows.append(ModelRow(rows[2].model, "LAP full (landmark prior), 6 photos", 6))
    targets = targets_from_evalset(args.testset, 6, args.max_identities)
    table = compare(targets, rows)
    for row in table:
        row["train_minutes"] = minutes.get(row["name"].replace(", 6 photos", ""))
    (out / "table.json").write_text(json.dumps(table, indent=2))
    (out / "table.md").write_text(format_table(table, len(targets)) + "\n")
    print(format_table(table, len(targets)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
