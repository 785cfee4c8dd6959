"""Training: the three stages of section 4.3, the curriculum, optimisers, checkpoints, logs and DDP.

No model math lives here: the forward is :class:`lap_model.model.LAPModel`, the objective is
:mod:`lap_model.losses`.  Checkpoints are safetensors (weights and Adam state) with the progress in
their metadata, so resuming never unpickles anything.
"""

from __future__ import annotations

import csv
import json
import math
import os
import sys
import time
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
import torch
import torch.distributed as dist

from . import __version__
from .config import Config, StageConfig, to_dict
from .losses import aggregation_loss, depth_supervision, personalization_loss, view_depth_supervision
from .model import LAPModel

CHECKPOINT_NAME = "checkpoint.safetensors"


@dataclass
class Progress:
    stage: int = 0  # index into cfg.train.stages
    step: int = 0  # step within the stage
    global_step: int = 0
    seconds: float = 0.0  # training wall-clock so far, across resumes


def stage_difficulty(stage: StageConfig, step: int, curriculum: bool) -> float:
    """The curriculum walks linearly from the stage's start difficulty to its end; without it, always hard."""
    if not curriculum:
        return stage.difficulty_end if stage.difficulty_end > 0 else 1.0
    t = min(1.0, step / max(1, stage.steps - 1))
    return stage.difficulty_start + t * (stage.difficulty_end - stage.difficulty_start)


def depth_supervision_weight(cfg: Config, stage_index: int, step: int) -> float:
    """Documented deviation: ground-truth depth guides the easy end of stage 1, fading to its end value."""
    loss = cfg.model.loss
    if stage_index > 0:
        return loss.depth_supervision_end
    stage = cfg.train.stages[0]
    t = min(1.0, step / max(1, stage.steps - 1))
    # cosine fade: strong at the easy start, gone (or at the floor) once the curriculum is hard
    return loss.depth_supervision_end + (loss.depth_supervision_start - loss.depth_supervision_end) * 0.5 * (
        1 + math.cos(math.pi * t)
    )


def _trainable(model: LAPModel, stage: StageConfig, single_image: bool):
    if stage.name == "aggregate" or single_image:
        return list(model.aggregation_parameters())
    if stage.name == "personalize":
        return list(model.personalization_parameters())
    if stage.name == "joint":
        return list(model.parameters())
    raise ValueError(f"unknown stage {stage.name!r}; use 'aggregate', 'personalize' or 'joint'")


def target_face(batch: dict, size: int):
    """(B, R, R) bool: the target photo's face from its region labels (None without labels)."""
    if "regions" not in batch:
        return None
    face = (batch["regions"][:, 0] > 0).float()[:, None]
    if face.shape[-1] != size:
        face = torch.nn.functional.interpolate(face, size=(size, size), mode="nearest")
    return face[:, 0] > 0.5


def stage_losses(model, batch: dict, stage: StageConfig, cfg: Config, ds_weight: float):
    """One forward and the stage's objective.  Returns (total, {name: float}, output)."""
    single = cfg.train.single_image
    photos, set_mask = batch["photos"], batch["set_mask"]
    target = batch.get("target", photos[:, 0])
    personalize = not single and stage.name != "aggregate"
    render_set = stage.name != "personalize" or single
    out = model(
        photos,
        target=target,
        target_index=0,
        set_mask=set_mask,
        resolution=stage.target_size,
        personalize=personalize,
        render_set=render_set,
        prior=batch.get("prior"),
    )
    lcfg = cfg.model.loss
    logs = {}
    total = photos.new_zeros(())
    if render_set:
        regions = batch.get("regions") if lcfg.use_relaxed and not single else None
        agg, terms = aggregation_loss(out, photos, set_mask, lcfg, regions)
        total = total + agg
        logs.update({f"agg_{k}": float(v.detach()) for k, v in terms.items()})
    if personalize:
        per, terms = personalization_loss(out, target, lcfg, target_face(batch, stage.target_size))
        total = total + per
        logs.update({f"per_{k}": float(v.detach()) for k, v in terms.items()})
    if ds_weight > 0 and "canonical_depth" in batch:
        r = cfg.model.renderer
        ds = depth_supervision(out, batch["canonical_depth"], 0.5 * (r.max_depth - r.min_depth))
        total = total + ds_weight * ds
        logs["depth_sup"] = float(ds.detach())
    view_sup = lcfg.view_depth_supervision or lcfg.view_normal_supervision
    if view_sup and "depth_view" in batch:
        si, normal = view_depth_supervision(out, batch["depth_view"][:, 0], cfg.model.renderer.fov_deg)
        total = total + lcfg.view_depth_supervision * si + lcfg.view_normal_supervision * normal
        logs["view_si"], logs["view_normal"] = float(si.detach()), float(normal.detach())
    logs["total"] = float(total.detach())
    return total, logs, out


def _resize_maps(x: torch.Tensor, size: int, mode: str) -> torch.Tensor:
    """Resize the two trailing (map) dimensions of any (..., S, S) tensor, keeping its dtype."""
    lead = x.shape[:-2]
    flat = x.reshape(-1, 1, *x.shape[-2:]).float()
    kwargs = {"antialias": True, "align_corners": False} if mode == "bilinear" else {}
    out = torch.nn.functional.interpolate(flat, size=(size, size), mode=mode, **kwargs)
    return out.to(x.dtype).reshape(*lead, size, size)


def prepare_batch(batch: dict, target_size: int, device) -> dict:
    """Move a source batch to ``device``; photos larger than 64 px give the target at ``target_size``
    and every map of the photos' size follows them down to 64 px (the aggregation nets see 64 px):
    the photos antialiased, labels and ground truth by nearest neighbour."""
    batch = {k: (v.to(device) if torch.is_tensor(v) or hasattr(v, "photo_depth") else v)
             for k, v in batch.items()}  # fmt: skip
    size = batch["photos"].shape[-1]
    if size == 64 and target_size == 64:
        return batch
    target = batch["photos"][:, 0]
    batch["target"] = target if size == target_size else _resize_maps(target, target_size, "bilinear")
    if size != 64:
        maps = [k for k, v in batch.items() if torch.is_tensor(v) and v.shape[-2:] == (size, size)]
        for key in (k for k in maps if k != "target"):
            batch[key] = _resize_maps(batch[key], 64, "bilinear" if key == "photos" else "nearest")
    return batch


class CheckpointIO:
    """Weights + Adam state + progress in one safetensors file (no pickle)."""

    @staticmethod
    def save(path: Path, model: LAPModel, optimizer, progress: Progress, cfg: Config):
        from safetensors.torch import save_file

        tensors = {f"model.{k}": v.detach().cpu().contiguous() for k, v in model.state_dict().items()}
        opt_state = optimizer.state_dict()
        for pid, state in opt_state["state"].items():
            for name, value in state.items():
                t = value if torch.is_tensor(value) else torch.tensor(value)
                tensors[f"opt.{pid}.{name}"] = t.detach().cpu().contiguous()
        meta = {
            "progress": json.dumps(progress.__dict__),
            "config": json.dumps(to_dict(cfg)),
            "package_version": __version__,
            "param_groups": json.dumps(
                [{k: v for k, v in g.items() if k != "params"} for g in opt_state["param_groups"]]
            ),
        }
        tmp = path.with_suffix(".tmp")
        save_file(tensors, str(tmp), metadata=meta)
        os.replace(tmp, path)

    @staticmethod
    def load(path: Path):
        from safetensors import safe_open

        with safe_open(str(path), framework="pt") as f:
            meta = f.metadata()
            tensors = {k: f.get_tensor(k) for k in f.keys()}
        model_state = {k[6:]: v for k, v in tensors.items() if k.startswith("model.")}
        opt = {}
        for k, v in tensors.items():
            if k.startswith("opt."):
                _, pid, name = k.split(".", 2)
                opt.setdefault(int(pid), {})[name] = v
        return model_state, opt, Progress(**json.loads(meta["progress"])), meta


def _restore_optimizer(optimizer, opt_state: dict):
    if not opt_state:
        return
    sd = optimizer.state_dict()
    sd["state"] = {
        pid: {k: (v if k != "step" else v.float()) for k, v in s.items()} for pid, s in opt_state.items()
    }
    optimizer.load_state_dict(sd)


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

    from .renderer import depth_to_normals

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


def _is_main() -> bool:
    return not dist.is_available() or not dist.is_initialized() or dist.get_rank() == 0


def setup_distributed(device: str) -> tuple[int, int]:
    """Initialise torch.distributed when launched by torchrun (WORLD_SIZE > 1).  Returns (rank, world)."""
    world = int(os.environ.get("WORLD_SIZE", "1"))
    if world <= 1 or dist.is_initialized():
        return (dist.get_rank(), dist.get_world_size()) if dist.is_initialized() else (0, 1)
    backend = "nccl" if device.startswith("cuda") else "gloo"
    dist.init_process_group(backend)
    return dist.get_rank(), dist.get_world_size()


def make_source(cfg: Config, rank: int, image_size: int = 64, first_index: int = 0):
    """The synthetic pool for photos of ``image_size`` (64, or 128 for 128 px targets)."""
    from .data.synthetic import SyntheticFaces
    from .pool import GrowingPool

    faces = SyntheticFaces(replace(cfg.synthetic, image_size=image_size), seed=cfg.train.seed * 1000 + rank)
    # a resumed run starts past the identities it has already seen
    return GrowingPool(
        faces,
        new_per_step=cfg.train.pool_new_per_step,
        initial=cfg.train.pool_initial,
        first_index=first_index,
        renderer_cfg=cfg.model.renderer if cfg.model.prior == "landmarks" else None,
    )


def train(
    cfg: Config,
    out_dir: str | Path,
    device: str = "cpu",
    max_seconds: float | None = None,
    source=None,
    quiet: bool = False,
) -> Progress:
    """Run (or resume) the stages of ``cfg.train`` into ``out_dir``.  Returns the final progress."""
    out_dir = Path(out_dir)
    rank, world = setup_distributed(device)
    main = rank == 0
    if main:
        out_dir.mkdir(parents=True, exist_ok=True)
        (out_dir / "samples").mkdir(exist_ok=True)
        (out_dir / "config.json").write_text(json.dumps(to_dict(cfg), indent=2))
    if cfg.train.threads:
        torch.set_num_threads(cfg.train.threads)
    torch.manual_seed(cfg.train.seed + rank)
    model = LAPModel(cfg.model).to(device)
    ckpt_path = out_dir / CHECKPOINT_NAME
    progress, opt_state = Progress(), {}
    if ckpt_path.exists():
        state, opt_state, progress, _ = CheckpointIO.load(ckpt_path)
        # An ablation may branch from another run's checkpoint with fewer modules (no filtered connection,
        # no injection): extra tensors are dropped, but every tensor this model needs must be there.
        missing, _ = model.load_state_dict(state, strict=False)
        if missing:
            raise ValueError(
                f"{ckpt_path}: checkpoint lacks {len(missing)} tensors of this model, e.g. {missing[:3]}"
            )
    sources = {}  # one pool per photo size; stages with 128 px targets render 128 px photos
    log = TrainLog(out_dir, main)
    rng = np.random.default_rng(cfg.train.seed * 7919 + rank * 104729 + progress.global_step)
    started = time.time()
    base_seconds = progress.seconds

    while progress.stage < len(cfg.train.stages):
        stage = cfg.train.stages[progress.stage]
        params = _trainable(model, stage, cfg.train.single_image)
        for p in model.parameters():
            p.requires_grad_(False)
        for p in params:
            p.requires_grad_(True)
        net = model
        if world > 1:
            net = torch.nn.parallel.DistributedDataParallel(model, find_unused_parameters=True)
        optimizer = torch.optim.Adam(params, lr=stage.lr, betas=(0.9, 0.999))
        _restore_optimizer(optimizer, opt_state)
        opt_state = {}
        while progress.step < stage.steps:
            if max_seconds is not None and time.time() - started > max_seconds:
                _finish(ckpt_path, model, optimizer, progress, cfg, log, base_seconds, started, main)
                return progress
            difficulty = stage_difficulty(stage, progress.step, cfg.train.curriculum)
            size = 64 if stage.target_size <= 64 else 128
            if size not in sources:
                sources[size] = (
                    source
                    if (source is not None and size == 64)
                    else make_source(
                        cfg, rank, size, first_index=progress.global_step * cfg.train.pool_new_per_step
                    )
                )
            batch = sources[size].sample_batch(
                cfg.train.batch_identities,
                set_size_range=(1, 1) if cfg.train.single_image else (cfg.train.min_set, cfg.train.max_set),
                difficulty=difficulty,
                rng=rng,
            )
            batch = prepare_batch(batch, stage.target_size, device)
            ds_weight = depth_supervision_weight(cfg, progress.stage, progress.step)
            total, logs, out = stage_losses(net, batch, stage, cfg, ds_weight)
            optimizer.zero_grad(set_to_none=True)
            total.backward()
            optimizer.step()
            progress.step += 1
            progress.global_step += 1
            progress.seconds = base_seconds + time.time() - started
            if main and (progress.step % cfg.train.log_every == 0 or progress.step == 1):
                log.log(
                    {
                        "global_step": progress.global_step,
                        "stage": stage.name,
                        "step": progress.step,
                        "seconds": round(progress.seconds, 1),
                        "difficulty": round(difficulty, 3),
                        "depth_sup_weight": round(ds_weight, 4),
                        **logs,
                    }
                )
                if not quiet:
                    _print_progress(stage, progress, logs)
            if main and progress.step % cfg.train.sample_every == 0:
                save_samples(
                    out_dir / "samples" / f"{progress.global_step:06d}_{stage.name}.png",
                    batch,
                    out,
                    cfg.model.renderer,
                )
                log.plot()
            if progress.step % cfg.train.checkpoint_every == 0 and main:
                CheckpointIO.save(ckpt_path, model, optimizer, progress, cfg)
        progress.stage += 1
        progress.step = 0
        if main:  # the next stage has its own optimiser: store none, so a resume starts it fresh
            CheckpointIO.save(ckpt_path, model, _empty_optimizer(), progress, cfg)
    _finish(ckpt_path, model, None, progress, cfg, log, base_seconds, started, main)
    return progress


def _finish(ckpt_path, model, optimizer, progress, cfg, log, base_seconds, started, main):
    progress.seconds = base_seconds + time.time() - started
    if main:
        if optimizer is not None:
            CheckpointIO.save(ckpt_path, model, optimizer, progress, cfg)
        else:
            CheckpointIO.save(ckpt_path, model, _empty_optimizer(), progress, cfg)
        log.plot()
        export_weights(model, cfg, ckpt_path.parent / "model.safetensors", progress)


def _empty_optimizer():
    return torch.optim.Adam([torch.zeros(1, requires_grad=True)])


def export_weights(model: LAPModel, cfg: Config, path: Path, progress: Progress, model_id: str = "lap-face"):
    """The inference weights (no optimiser state), stamped through :mod:`lap_model.weights`."""
    from .weights import save_model_file

    recipe = {"progress": progress.__dict__, "train": to_dict(cfg.train), "synthetic": to_dict(cfg.synthetic)}
    save_model_file(
        path, model.state_dict(), to_dict(cfg.model), recipe=recipe, model_id=model_id, overwrite=True
    )


def _print_progress(stage: StageConfig, progress: Progress, logs: dict):
    done = progress.step / stage.steps
    bar = "#" * int(done * 30)
    print(
        f"\r[{stage.name:11s}] {bar:30s} {progress.step:6d}/{stage.steps} "
        f"loss {logs['total']:.4f} ({progress.seconds:.0f}s)",
        end="\n" if progress.step == stage.steps else "",
        file=sys.stderr,
        flush=True,
    )


def main(argv=None) -> int:
    """``lap-train --config FILE --out DIR``: run or resume training (a checkpoint in DIR resumes it)."""
    import argparse

    from .config import load_config
    from .errors import LapError

    p = argparse.ArgumentParser(prog="lap-train", description=main.__doc__)
    p.add_argument(
        "--config", help="JSON file overriding lap_model.config defaults (unknown keys are errors)"
    )
    p.add_argument(
        "--out", required=True, help="run folder: checkpoint, losses.csv/png, samples/, model.safetensors"
    )
    p.add_argument(
        "--device", default="cpu", help="cpu or cuda[:N]; under torchrun each rank takes its own GPU"
    )
    p.add_argument("--max-minutes", type=float, default=None, help="stop (with a checkpoint) after this long")
    p.add_argument("--quiet", action="store_true")
    args = p.parse_args(argv)
    try:
        cfg = load_config(args.config) if args.config else Config()
        device = args.device
        if device.startswith("cuda") and "LOCAL_RANK" in os.environ:
            device = f"cuda:{os.environ['LOCAL_RANK']}"
        progress = train(
            cfg,
            args.out,
            device=device,
            max_seconds=None if args.max_minutes is None else args.max_minutes * 60,
            quiet=args.quiet,
        )
    except LapError as exc:
        print(f"lap-train: {exc}", file=sys.stderr)
        return 2
    finally:
        if dist.is_available() and dist.is_initialized():
            dist.destroy_process_group()
    done = progress.stage >= len(cfg.train.stages)
    print(
        f"lap-train: {'finished' if done else 'paused'} at stage {progress.stage} step {progress.step} "
        f"({progress.global_step} steps, {progress.seconds / 60:.1f} min); weights in {Path(args.out) / 'model.safetensors'}",  # noqa: E501
        file=sys.stderr,
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
