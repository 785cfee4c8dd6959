"""Issue 10's held-out numbers over every reported set of collections, with how sure they are.

    python scripts/pool_heldout.py [docs/results/texture_heldout_*.json ...] [--resamples 10000]

Each file is what ``scripts/measure_texture.py --json`` wrote for one run of held-out synthetic
collections (0-9, 20-39, 40-59; 10-19 tuned the blend and are never reported).  For each set and for
all of them pooled, it prints the mean texture PSNR and left-out-photo SSIM, a 95 % bootstrap interval
of the mean (collections resampled with replacement, a fixed seed), and the same SSIM for the
ground-truth reference on the same collections (the true albedo, depth, view and Lambertian light), so
that a hard set shows as hard for the truth too.  A collection in two files is an error: pooling would
count it twice.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
DEFAULT_FILES = ("texture_heldout_0_9.json", "texture_heldout_20_39.json", "texture_heldout_40_59.json")
TARGETS = {"albedo_psnr": 25.0, "heldout_ssim": 0.75}


def bootstrap_interval(values, resamples: int = 10000, seed: int = 0, level: float = 0.95):
    """(low, high): the percentile bootstrap interval of the mean of ``values``."""
    values = np.asarray(values, dtype=np.float64)
    rng = np.random.default_rng(seed)
    means = values[rng.integers(0, len(values), (resamples, len(values)))].mean(axis=1)
    tail = 100 * (1 - level) / 2
    return float(np.percentile(means, tail)), float(np.percentile(means, 100 - tail))


def load_sets(paths) -> list[dict]:
    """The runs, each {"name", "collections", "ours", "reference", "model"}; ValueError when two runs
    share a collection or a run's lists disagree in length."""
    sets, seen = [], {}
    for path in paths:
        run = json.loads(Path(path).read_text())
        collections = [int(k) for k in run["collections"]]
        for key in ("albedo_psnr", "heldout_ssim"):
            if len(run["ours"][key]) != len(collections) or len(run["reference"][key]) != len(collections):
                raise ValueError(f"{path}: {key} has not one score per collection")
        for k in collections:
            if k in seen:
                raise ValueError(f"collection {k} is in both {seen[k]} and {path}")
            seen[k] = path
        name = f"{min(collections)}-{max(collections)}"
        sets.append({"name": name, "collections": collections, "ours": run["ours"],
                     "reference": run["reference"], "model": run.get("model", "?")})  # fmt: skip
    return sets


def pooled(sets: list[dict]) -> dict:
    """One set holding every collection of ``sets``."""
    join = lambda part, key: [v for s in sets for v in s[part][key]]  # noqa: E731
    return {"name": "pooled", "collections": [k for s in sets for k in s["collections"]],
            "ours": {key: join("ours", key) for key in TARGETS},
            "reference": {key: join("reference", key) for key in TARGETS}}  # fmt: skip


def summary_rows(sets: list[dict], resamples: int) -> list[dict]:
    """Per set (then pooled, when there are several): n, and per score its mean, interval and the
    reference's mean."""
    rows = []
    for s in sets + ([pooled(sets)] if len(sets) > 1 else []):
        row = {"name": s["name"], "n": len(s["collections"])}
        for key in TARGETS:
            ours = s["ours"][key]
            row[key] = (float(np.mean(ours)), *bootstrap_interval(ours, resamples),
                        float(np.mean(s["reference"][key])))  # fmt: skip
        rows.append(row)
    return rows


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    shipped = [str(ROOT / "docs" / "results" / name) for name in DEFAULT_FILES]
    parser.add_argument("files", nargs="*", default=shipped)
    parser.add_argument("--resamples", type=int, default=10000)
    args = parser.parse_args(argv)
    try:
        sets = load_sets(args.files)
    except (OSError, ValueError, KeyError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(f"model: {', '.join(sorted({s['model'] for s in sets}))}; 95 % bootstrap intervals of the mean")
    print(f"{'collections':>12} {'n':>3}  {'texture PSNR dB (target 25)':>34}  "
          f"{'left-out SSIM (target 0.75)':>36}")  # fmt: skip
    for row in summary_rows(sets, args.resamples):
        psnr, ssim = row["albedo_psnr"], row["heldout_ssim"]
        print(f"{row['name']:>12} {row['n']:>3}  {psnr[0]:6.2f} [{psnr[1]:5.2f}, {psnr[2]:5.2f}] "
              f"truth {psnr[3]:5.2f}  {ssim[0]:7.4f} [{ssim[1]:.3f}, {ssim[2]:.3f}] truth {ssim[3]:.3f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
