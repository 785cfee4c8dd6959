"""Rebuild the shipped model, ``lap-default``, end to end: seven training runs, each grafted onto the one
before, then (with ``--ship``) the last one shipped with the others as its lineage.

    python scripts/build_default_model.py runs/default              # train the seven runs (resumable)
    python scripts/build_default_model.py runs/default --ship       # ... then replace lap-default
    python scripts/build_default_model.py runs/default --dry-run    # print the commands only

The recipe is :data:`RECIPE` (docs/training.md, "The shipped model", gives what each run changes and
what it scored).  Each run is ``lap-train`` on a config in ``configs/``; a run after the first starts
from the previous run's checkpoint through ``scripts/graft_run.py`` (new parts start at zero).  Run
the command again after a stop: a run whose folder already holds a checkpoint resumes instead of being
grafted again.  The first five train on the canonical-mesh generator, the last two on it and the
ICT-FaceKit generator mixed.  It takes about 2.5 hours on a 2-core CPU.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

from lap_model.train import CHECKPOINT_NAME

ROOT = Path(__file__).resolve().parents[1]


@dataclass(frozen=True)
class Run:
    name: str
    config: str  # relative to the repository root
    stop_at_step: int | None = None  # stop early (a longer config cut short where it served best)


RECIPE = (
    Run("prior_v3", "configs/ship_prior.json"),
    Run("prior_v5", "configs/ship_prior_heavy.json"),
    Run("prior_v6", "configs/ship_prior_pixel_start.json", stop_at_step=325),
    Run("prior_v7", "configs/ship_prior_pixel.json"),
    Run("prior_v8", "configs/ship_prior_pixel_anneal.json"),
    Run("mixed_v9", "configs/ship_mixed.json"),
    Run("mixed_v10", "configs/ship_mixed_anneal.json"),
)


def commands(out: Path, ship: bool) -> list[list[str]]:
    """Every command of the rebuild, in order.  A graft is left out where its run already has a
    checkpoint (the run then resumes from it)."""
    python = sys.executable
    steps = []
    for before, run in zip((None, *RECIPE), RECIPE, strict=False):
        folder = out / run.name
        if before is not None and not (folder / CHECKPOINT_NAME).exists():
            steps.append([python, str(ROOT / "scripts" / "graft_run.py"), str(out / before.name),
                          str(ROOT / run.config), str(folder)])  # fmt: skip
        train = [python, "-m", "lap_model.train", "--config", str(ROOT / run.config), "--out", str(folder)]
        steps.append(train + (["--stop-at-step", str(run.stop_at_step)] if run.stop_at_step else []))
    if ship:
        after = [arg for run in RECIPE[:-1] for arg in ("--after", str(out / run.name))]
        steps.append([python, str(ROOT / "scripts" / "ship_model.py"), str(out / RECIPE[-1].name), *after,
                      "--target-sizes", "64", "--overwrite"])  # fmt: skip
    return steps


def main(argv=None) -> int:
    formatter = argparse.RawDescriptionHelpFormatter
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=formatter)
    parser.add_argument("out", type=Path, help="folder for the seven run folders")
    parser.add_argument("--ship", action="store_true", help="then ship the last run as lap-default")
    parser.add_argument("--dry-run", action="store_true", help="print the commands, run nothing")
    args = parser.parse_args(argv)
    for command in commands(args.out, args.ship):
        print(" ".join(command), flush=True)
        if not args.dry_run:
            result = subprocess.run(command, check=False)
            if result.returncode != 0:
                print(f"error: exit status {result.returncode} from the command above", file=sys.stderr)
                return result.returncode
    return 0


if __name__ == "__main__":
    sys.exit(main())
