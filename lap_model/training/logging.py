"""What a training run shows and leaves behind: the losses CSV and plot, sample grids, a progress bar."""

from __future__ import annotations

import csv
import sys
from pathlib import Path

import numpy as np
import torch

from ..config import StageConfig
from .checkpoint import Progress


class TrainLog:
    """CSV of every logged step, a PNG of the curves, and PNG sample grids."""

    def __init__(self, out_dir: Path, enabled: bool):
        self.out_dir = out_dir
        self.enabled = enabled
        self.csv_path = out_dir / "losses.csv"
        self.rows: list[dict] = []
        if enabled and self.csv_path.exists():
            with open(self.csv_path) as f:
                self.rows = list(csv.DictReader(f))

    def log(self, row: dict):
        if not self.enabled:
            return
        self.rows.append(row)
        keys = sorted({k for r in self.rows for k in r})
        with open(self.csv_path, "w", newline="") as f:
            w = csv.DictWriter(f, fieldnames=keys)
            w.writeheader()
            w.writerows(self.rows)

    def plot(self):
        if not self.enabled or not self.rows:
            return
        try:
            import matplotlib

            matplotlib.use("Agg")
            import matplotlib.pyplot as plt
        except ImportError:  # matplotlib is a test extra; the CSV is always written
            return
        keys = [
            k for k in self.rows[-1] if k not in ("global_step", "stage", "step", "seconds", "difficulty")
        ]
        fig, ax = plt.subplots(figsize=(8, 4.5))
        xs = [float(r["global_step"]) for r in self.rows]
        for k in sorted(keys):
            ys = [float(r[k]) if r.get(k) not in (None, "") else np.nan for r in self.rows]
            ax.plot(xs, ys, label=k, lw=1)
        ax.set_xlabel("step")
        ax.set_ylabel("loss")
        ax.legend(fontsize=6, ncol=3)
        ax.grid(alpha=0.3)
        fig.tight_layout()
        fig.savefig(self.out_dir / "losses.png", dpi=110)
        plt.close(fig)


def save_samples(path: Path, batch: dict, out, renderer_cfg, max_rows: int = 6):
    """A PNG grid: input, reconstruction, canonical albedo, shaded canonical depth, personalised depth."""
    from PIL import Image

    from ..renderer import depth_to_normals

    def img(x):  # (3, H, W) in [-1, 1] -> uint8 (64, 64, 3)
        x = torch.nn.functional.interpolate(
            x[None].float(), size=(64, 64), mode="bilinear", align_corners=False
        )[0]
        return (x.clamp(-1, 1) / 2 + 0.5).permute(1, 2, 0).cpu().numpy()

    def shade(depth):  # (H, W) -> grey shaded normal image
        n = depth_to_normals(depth[None].float(), renderer_cfg.fov_deg)[0]
        s = (-n[..., 2]).clamp(0, 1)[None].repeat(3, 1, 1) * 2 - 1
        return img(s)

    rows = []
    b = min(max_rows, batch["photos"].shape[0])
    with torch.no_grad():
        for i in range(b):
            cols = [img(batch["photos"][i, 0])]
            cols.append(img(out.recon[i, 0]) if out.recon is not None else img(out.target_recon[i]))
            cols += [
                img(out.canon_albedo[i]),
                shade(out.canon_depth[i]),
                img(out.target_recon[i]),
                shade(out.target_depth[i]),
            ]
            if "canonical_depth" in batch:
                gt = torch.nan_to_num(batch["canonical_depth"][i], nan=renderer_cfg.border_depth)
                cols.append(shade(gt))
            rows.append(np.concatenate(cols, axis=1))
    grid = (np.concatenate(rows, axis=0) * 255).round().astype(np.uint8)
    Image.fromarray(grid).save(path)


class StageBar:
    """One tqdm bar a stage on stderr (the bar lap-reconstruct draws), moved at every logged step."""

    def __init__(self, enabled: bool, stream=None):
        self.enabled, self.stream, self.bar = enabled, stream or sys.stderr, None

    def start(self, stage: StageConfig, progress: Progress) -> None:
        from tqdm import tqdm

        self.close()
        self.bar = tqdm(
            total=stage.steps, initial=progress.step, desc=f"[{stage.name}]", file=self.stream,
            disable=not self.enabled, leave=True, dynamic_ncols=True,
        )  # fmt: skip

    def update(self, progress: Progress, logs: dict) -> None:
        if self.bar is None:
            return
        self.bar.set_postfix_str(f"loss {logs['total']:.4f} ({progress.seconds:.0f}s)", refresh=False)
        self.bar.update(progress.step - self.bar.n)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()
            self.bar = None
