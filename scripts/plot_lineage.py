"""The shipped model's training curves across the runs it was grafted through, as one CSV and plot.

    python scripts/plot_lineage.py runs/prior_v3 runs/prior_v5 runs/prior_v6 runs/prior_v7 runs/prior_v8 \
        --csv docs/results/prior_training_losses.csv --png docs/img/prior_training_losses.png

Each run's ``losses.csv`` (``lap-train``) is taken up to the step its checkpoint reached (a run stopped
early and grafted on keeps only what the next run started from), its steps offset by the runs before
it.  The plot shows the terms scored in the view (what SIDE and MAD measure), the canonical depth
guidance and the pose term, smoothed over 10 log rows, with a line at each graft, and the curriculum's
difficulty (the errors rise with it: later photos are harder).
"""

from __future__ import annotations

import argparse
import csv
import sys
from pathlib import Path

import numpy as np

TERMS = ("view_si", "view_normal", "view_pose", "depth_sup", "total", "difficulty")


def run_rows(run: Path) -> list[dict]:
    """The run's logged rows up to the step of its checkpoint."""
    from lap_model.train import CHECKPOINT_NAME, CheckpointIO

    _, _, progress, _ = CheckpointIO.load(run / CHECKPOINT_NAME)
    with open(run / "losses.csv") as f:
        rows = [r for r in csv.DictReader(f) if int(r["global_step"]) <= progress.global_step]
    return rows


def lineage(runs: list[Path]) -> list[dict]:
    out, offset = [], 0
    for run in runs:
        rows = run_rows(run)
        for r in rows:
            out.append({"run": run.name, "step": offset + int(r["global_step"]),
                        **{k: r.get(k, "") for k in TERMS}})  # fmt: skip
        offset += int(rows[-1]["global_step"]) if rows else 0
    return out


def smooth(values: list[str], width: int = 10) -> np.ndarray:
    v = np.array([float(x) if x not in ("", None) else np.nan for x in values])
    out = np.full_like(v, np.nan)
    for i in range(len(v)):
        window = v[max(0, i - width + 1) : i + 1]
        if np.isfinite(window).any():
            out[i] = np.nanmean(window)
    return out


def plot(rows: list[dict], png: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    steps = np.array([r["step"] for r in rows])
    fig, axes = plt.subplots(1, 2, figsize=(11, 4))
    for ax, terms in zip(axes, (("view_si", "view_pose"), ("view_normal", "depth_sup")), strict=True):
        for term in terms:
            ax.plot(steps, smooth([r[term] for r in rows]), label=term, lw=1.2)
        for i in range(1, len(rows)):
            if rows[i]["run"] != rows[i - 1]["run"]:
                ax.axvline(rows[i]["step"], color="k", lw=0.6, alpha=0.4)
                ax.text(rows[i]["step"], ax.get_ylim()[1], f" {rows[i]['run']}", fontsize=7, va="top")
        twin = ax.twinx()  # the losses follow the curriculum: harder photos, larger errors
        twin.plot(steps, [float(r["difficulty"]) for r in rows], color="0.6", ls="--", lw=0.8)
        twin.set_ylabel("curriculum difficulty (dashed)", fontsize=8)
        ax.set_xlabel("step (across the grafted runs)")
        ax.legend(fontsize=8)
        ax.grid(alpha=0.3)
    axes[0].set_title("scale-invariant depth error in the view (x1e-2), pose error", fontsize=9)
    axes[1].set_title("normal error in the view (1 - cos), canonical depth L1", fontsize=9)
    fig.tight_layout()
    png.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(png, dpi=110)
    plt.close(fig)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("runs", nargs="+", type=Path)
    p.add_argument("--csv", type=Path, required=True)
    p.add_argument("--png", type=Path, required=True)
    args = p.parse_args(argv)
    rows = lineage(args.runs)
    args.csv.parent.mkdir(parents=True, exist_ok=True)
    with open(args.csv, "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=["run", "step", *TERMS])
        writer.writeheader()
        writer.writerows(rows)
    plot(rows, args.png)
    print(f"{len(rows)} rows from {len(args.runs)} runs -> {args.csv}, {args.png}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
