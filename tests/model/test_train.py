"""Training runs, checkpoints and resumes, writes its logs, and runs under torchrun with gloo."""

import csv
import json
import os
import subprocess
import sys

import torch

from lap_model.config import Config, from_dict
from lap_model.train import CHECKPOINT_NAME, CheckpointIO, train
from lap_model.weights import load_model_file

TINY = {
    "model": {"network": {"nf": 8, "zdim": 16, "agg_channels": 16, "target_sizes": [64]}},
    "train": {
        "batch_identities": 2,
        "max_set": 3,
        "log_every": 1,
        "sample_every": 2,
        "checkpoint_every": 1,
        "threads": 1,
        "stages": [
            {"name": "aggregate", "steps": 2, "difficulty_start": 0.0, "difficulty_end": 0.5},
            {"name": "personalize", "steps": 1},
            {"name": "joint", "steps": 1},
        ],
    },
}


def tiny_cfg(**train) -> Config:
    data = json.loads(json.dumps(TINY))
    data["train"].update(train)
    return from_dict(data)


def test_training_walks_all_stages_and_writes_its_files(tmp_path):
    cfg = tiny_cfg()
    progress = train(cfg, tmp_path, quiet=True)
    assert progress.stage == 3 and progress.global_step == 4
    rows = list(csv.DictReader(open(tmp_path / "losses.csv")))
    assert [r["stage"] for r in rows] == ["aggregate", "aggregate", "personalize", "joint"]
    assert torch.isfinite(torch.tensor([float(r["total"]) for r in rows])).all()
    assert (tmp_path / "losses.png").stat().st_size > 1000
    assert any(p.suffix == ".png" for p in (tmp_path / "samples").iterdir())
    state, meta = load_model_file(tmp_path / "model.safetensors")
    assert meta.config["network"]["nf"] == 8 and meta.recipe["progress"]["global_step"] == 4


def test_personalize_stage_only_changes_the_refiners(tmp_path):
    cfg = tiny_cfg(stages=[{"name": "aggregate", "steps": 1}])
    train(cfg, tmp_path / "a", quiet=True, max_seconds=None)
    s1, _, _, _ = CheckpointIO.load(tmp_path / "a" / CHECKPOINT_NAME)
    cfg2 = tiny_cfg(stages=[{"name": "aggregate", "steps": 1}, {"name": "personalize", "steps": 4}])
    # resume the run with a personalize stage added: the aggregation weights must stay frozen
    train(cfg2, tmp_path / "a", quiet=True)
    s2, _, progress, _ = CheckpointIO.load(tmp_path / "a" / CHECKPOINT_NAME)
    assert progress.global_step == 5
    assert torch.equal(s1["view_net.net.0.0.weight"], s2["view_net.net.0.0.weight"])
    assert torch.equal(s1["depth_decoder.net.0.weight"], s2["depth_decoder.net.0.weight"])
    changed = [k for k in s1 if "refiners" in k and not torch.equal(s1[k], s2[k])]
    assert changed


def test_resume_continues_from_the_checkpoint(tmp_path):
    cfg = tiny_cfg()
    p = train(cfg, tmp_path, quiet=True, max_seconds=0.0)  # stops at once with a checkpoint
    assert p.global_step == 0 and (tmp_path / CHECKPOINT_NAME).exists()
    p = train(cfg, tmp_path, quiet=True)
    assert p.global_step == 4 and p.stage == 3


def test_stop_at_step_leaves_a_checkpoint_at_that_step(tmp_path):
    from lap_model.training.loop import main

    config = tmp_path / "tiny.json"
    config.write_text(json.dumps(TINY))
    args = ["--config", str(config), "--out", str(tmp_path / "run"), "--stop-at-step", "3", "--quiet"]
    assert main(args) == 0
    _, _, progress, _ = CheckpointIO.load(tmp_path / "run" / CHECKPOINT_NAME)
    assert progress.global_step == 3 and progress.stage == 2  # two aggregate steps, one personalize
    assert train(tiny_cfg(), tmp_path / "run", quiet=True).global_step == 4  # and it resumes from there


def test_torchrun_with_two_gloo_processes(tmp_path):
    config = tmp_path / "tiny.json"
    data = json.loads(json.dumps(TINY))
    data["train"]["stages"] = [{"name": "aggregate", "steps": 2}, {"name": "joint", "steps": 1}]
    config.write_text(json.dumps(data))
    env = dict(os.environ, OMP_NUM_THREADS="1")
    cmd = [
        sys.executable,
        "-m",
        "torch.distributed.run",
        "--nproc_per_node=2",
        "--master_port=29531",
        "-m",
        "lap_model.train",
        "--config",
        str(config),
        "--out",
        str(tmp_path / "run"),
        "--quiet",
    ]
    out = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=300)
    assert out.returncode == 0, out.stderr[-3000:]
    assert "finished at stage 2" in out.stderr
    _, _, progress, _ = CheckpointIO.load(tmp_path / "run" / CHECKPOINT_NAME)
    assert progress.global_step == 3
