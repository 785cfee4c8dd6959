"""The stage loop: DDP setup, the batch sources, one optimiser a stage, logging and checkpoints."""

from __future__ import annotations

import json
import os
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import torch
import torch.distributed as dist

from ..config import Config, StageConfig, to_dict
from ..model import LAPModel
from . import checkpoint as ckpt
from .checkpoint import CHECKPOINT_NAME, CheckpointIO, Progress
from .logging import StageBar, TrainLog, save_samples
from .objective import depth_supervision_weight, prepare_batch, stage_difficulty, stage_losses


def is_main() -> bool:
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
    """The synthetic pool for photos of ``image_size`` (64, or 128 for 128 px targets), from the
    generator ``cfg.synthetic.generator`` names (the canonical mesh, ICT-FaceKit, or both mixed)."""
    from ..data.ict import make_faces
    from ..pool import GrowingPool

    faces = make_faces(replace(cfg.synthetic, image_size=image_size), seed=cfg.train.seed * 1000 + rank)
    # a resumed run starts past the identities it has already seen
    return GrowingPool(
        faces,
        new_per_step=cfg.train.pool_new_per_step,
        initial=cfg.train.pool_initial,
        first_index=first_index,
        renderer_cfg=cfg.model.renderer if cfg.model.prior == "landmarks" else None,
    )


def trainable(model: LAPModel, stage: StageConfig, single_image: bool):
    if stage.name == "aggregate" or single_image:
        return list(model.aggregation_parameters())
    if stage.name == "personalize":
        return list(model.personalization_parameters())
    if stage.name == "joint":
        return list(model.parameters())
    raise ValueError(f"unknown stage {stage.name!r}; use 'aggregate', 'personalize' or 'joint'")


class _Run:
    """One call of :func:`train`: the model, its progress, the sources and the logs of this rank."""

    def __init__(self, cfg: Config, out_dir: Path, device: str, source, quiet: bool):
        self.cfg, self.out_dir, self.device, self.source = cfg, out_dir, device, source
        self.rank, self.world = setup_distributed(device)
        self.main = self.rank == 0
        if self.main:
            out_dir.mkdir(parents=True, exist_ok=True)
            (out_dir / "samples").mkdir(exist_ok=True)
            (out_dir / "config.json").write_text(json.dumps(to_dict(cfg), indent=2))
        if cfg.train.threads:
            torch.set_num_threads(cfg.train.threads)
        torch.manual_seed(cfg.train.seed + self.rank)
        self.model = LAPModel(cfg.model).to(device)
        self.ckpt_path = out_dir / CHECKPOINT_NAME
        self.progress, self.opt_state = ckpt.resume(self.ckpt_path, self.model)
        self.sources = {}  # one pool per photo size; stages with 128 px targets render 128 px photos
        self.log = TrainLog(out_dir, self.main)
        self.bar = StageBar(self.main and not quiet)
        seed = cfg.train.seed * 7919 + self.rank * 104729 + self.progress.global_step
        self.rng = np.random.default_rng(seed)  # a resumed run draws batches it has not drawn yet
        self.started = time.time()
        self.base_seconds = self.progress.seconds

    def optimizer_for(self, stage: StageConfig):
        """The stage's network (DDP-wrapped on several ranks) and its Adam (resumed from a checkpoint)."""
        params = trainable(self.model, stage, self.cfg.train.single_image)
        for p in self.model.parameters():
            p.requires_grad_(False)
        for p in params:
            p.requires_grad_(True)
        net = self.model
        if self.world > 1:
            net = torch.nn.parallel.DistributedDataParallel(self.model, find_unused_parameters=True)
        optimizer = torch.optim.Adam(params, lr=stage.lr, betas=(0.9, 0.999))
        ckpt.restore_optimizer(optimizer, self.opt_state)
        self.opt_state = {}  # only the stage the checkpoint was written in resumes its Adam state
        return net, optimizer

    def batch(self, stage: StageConfig, difficulty: float) -> dict:
        cfg, size = self.cfg, 64 if stage.target_size <= 64 else 128
        if size not in self.sources:
            first = self.progress.global_step * cfg.train.pool_new_per_step
            given = self.source is not None and size == 64  # a caller's source serves the 64 px stages
            self.sources[size] = self.source if given else make_source(cfg, self.rank, size, first)
        set_range = (1, 1) if cfg.train.single_image else (cfg.train.min_set, cfg.train.max_set)
        batch = self.sources[size].sample_batch(
            cfg.train.batch_identities, set_size_range=set_range, difficulty=difficulty, rng=self.rng
        )
        return prepare_batch(batch, stage.target_size, self.device)

    def step(self, net, optimizer, stage: StageConfig) -> None:
        progress, cfg = self.progress, self.cfg
        difficulty = stage_difficulty(stage, progress.step, cfg.train.curriculum)
        batch = self.batch(stage, difficulty)
        ds_weight = depth_supervision_weight(cfg, progress.stage, progress.step)
        total, logs, out = stage_losses(net, batch, stage, cfg, ds_weight)
        optimizer.zero_grad(set_to_none=True)
        total.backward()
        optimizer.step()
        progress.step += 1
        progress.global_step += 1
        progress.seconds = self.base_seconds + time.time() - self.started
        if self.main:
            extra = {"difficulty": round(difficulty, 3), "depth_sup_weight": round(ds_weight, 4)}
            self.record(stage, optimizer, batch, out, {**extra, **logs})

    def record(self, stage: StageConfig, optimizer, batch: dict, out, logs: dict) -> None:
        """The main rank's log row, progress bar, sample grid and checkpoint after a step."""
        progress, train_cfg = self.progress, self.cfg.train
        if progress.step % train_cfg.log_every == 0 or progress.step == 1:
            head = {"global_step": progress.global_step, "stage": stage.name, "step": progress.step,
                    "seconds": round(progress.seconds, 1)}  # fmt: skip
            self.log.log({**head, **logs})
            self.bar.update(progress, logs)
        if progress.step % train_cfg.sample_every == 0:
            name = f"{progress.global_step:06d}_{stage.name}.png"
            save_samples(self.out_dir / "samples" / name, batch, out, self.cfg.model.renderer)
            self.log.plot()
        if progress.step % train_cfg.checkpoint_every == 0:
            CheckpointIO.save(self.ckpt_path, self.model, optimizer, progress, self.cfg)

    def finish(self, optimizer) -> Progress:
        """Checkpoint (with ``optimizer``'s state mid-stage, none between stages), plot and export."""
        self.bar.close()
        progress = self.progress
        progress.seconds = self.base_seconds + time.time() - self.started
        if self.main:
            optimizer = optimizer if optimizer is not None else ckpt.empty_optimizer()
            CheckpointIO.save(self.ckpt_path, self.model, optimizer, progress, self.cfg)
            self.log.plot()
            ckpt.export_weights(self.model, self.cfg, self.ckpt_path.parent / "model.safetensors", progress)
        return progress


def train(
    cfg: Config,
    out_dir: str | Path,
    device: str = "cpu",
    max_seconds: float | None = None,
    source=None,
    quiet: bool = False,
    stop_at_step: int | None = None,
) -> Progress:
    """Run (or resume) the stages of ``cfg.train`` into ``out_dir``.  Returns the final progress.

    ``max_seconds`` and ``stop_at_step`` (a global step) stop early with a checkpoint: a recipe that
    grafts onto a run stopped part-way through its stages can name the step it stopped at."""
    run = _Run(cfg, Path(out_dir), device, source, quiet)
    progress = run.progress
    while progress.stage < len(cfg.train.stages):
        stage = cfg.train.stages[progress.stage]
        net, optimizer = run.optimizer_for(stage)
        run.bar.start(stage, progress)
        while progress.step < stage.steps:
            if max_seconds is not None and time.time() - run.started > max_seconds:
                return run.finish(optimizer)
            if stop_at_step is not None and progress.global_step >= stop_at_step:
                return run.finish(optimizer)
            run.step(net, optimizer, stage)
        progress.stage += 1
        progress.step = 0
        if run.main:  # the next stage has its own optimiser: store none, so a resume starts it fresh
            CheckpointIO.save(run.ckpt_path, run.model, ckpt.empty_optimizer(), progress, cfg)
    return run.finish(None)


def main(argv=None) -> int:
    """``lap-train --config FILE --out DIR``: run or resume training (a checkpoint in DIR resumes it)."""
    import argparse
    import sys

    from ..config import load_config
    from ..errors import LapError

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
    p.add_argument("--stop-at-step", type=int, default=None, help="stop (with a checkpoint) at this step")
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
            stop_at_step=args.stop_at_step,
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
