"""The developer scripts' own functions (the scripts are run by hand; their maths is tested here), and
that each runs as ``python scripts/x.py`` against the installed package, never editing ``sys.path``."""

import ast
import importlib.util
import sys
from pathlib import Path

import numpy as np
import torch

ROOT = Path(__file__).resolve().parents[1]


def _script(name: str):
    spec = importlib.util.spec_from_file_location(name, ROOT / "scripts" / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module  # a dataclass looks its module up there
    spec.loader.exec_module(module)
    return module


def test_graft_run_starts_from_a_weights_file(tmp_path):
    from lap_model.train import CHECKPOINT_NAME, CheckpointIO
    from lap_model.weights import load_model_file

    graft = _script("graft_run")
    shipped = ROOT / "lap_model" / "weights" / "lap_default.safetensors"
    config = ROOT / "configs" / "ship_prior_pixel_anneal.json"  # the shipped model's architecture
    assert graft.main([str(shipped), str(config), str(tmp_path)]) == 0
    state, _, _, _ = CheckpointIO.load(tmp_path / CHECKPOINT_NAME)
    source, _ = load_model_file(shipped)
    assert set(source) <= set(state)
    assert all(torch.equal(state[k], v) for k, v in source.items())


def test_pool_heldout_pools_disjoint_sets_with_a_bootstrap_interval(tmp_path, capsys):
    import json

    import pytest

    pool = _script("pool_heldout")
    assert pool.bootstrap_interval([0.7] * 8) == pytest.approx((0.7, 0.7))
    rng = np.random.default_rng(1)
    values = rng.normal(0.76, 0.05, 200)
    low, high = pool.bootstrap_interval(values)
    half = 1.96 * values.std() / np.sqrt(len(values))  # the normal interval, for comparison
    assert low < values.mean() < high and abs((high - low) / 2 - half) < 0.2 * half

    def run(path, collections, ssim):
        scores = {"albedo_psnr": [26.0] * len(collections), "heldout_ssim": ssim}
        path.write_text(json.dumps({"model": "m", "collections": collections, "ours": scores,
                                    "reference": scores}))  # fmt: skip
        return str(path)

    a = run(tmp_path / "a.json", [0, 1], [0.70, 0.74])
    b = run(tmp_path / "b.json", [5, 6, 7, 8], [0.80, 0.78, 0.76, 0.82])
    rows = pool.summary_rows(pool.load_sets([a, b]), 500)
    assert [(r["name"], r["n"]) for r in rows] == [("0-1", 2), ("5-8", 4), ("pooled", 6)]
    assert rows[-1]["heldout_ssim"][0] == pytest.approx(np.mean([0.70, 0.74, 0.80, 0.78, 0.76, 0.82]))
    clash = run(tmp_path / "c.json", [1, 2], [0.7, 0.7])
    assert pool.main([a, clash]) == 2 and "collection 1" in capsys.readouterr().err
    assert pool.main([a, b]) == 0 and "pooled" in capsys.readouterr().out


def _edits_sys_path(tree: ast.AST) -> bool:
    """Whether the module calls a method of ``sys.path`` (insert, append, extend...) or assigns to it."""
    def is_sys_path(node) -> bool:
        return (isinstance(node, ast.Attribute) and node.attr == "path"
                and isinstance(node.value, ast.Name) and node.value.id == "sys")  # fmt: skip

    for node in ast.walk(tree):
        call = isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute)
        if call and is_sys_path(node.func.value):
            return True
        if isinstance(node, ast.Assign | ast.AugAssign) and any(
            is_sys_path(t) for t in (node.targets if isinstance(node, ast.Assign) else [node.target])
        ):
            return True
    return False


def test_no_script_edits_sys_path():
    assert _edits_sys_path(ast.parse("import sys\nsys.path.insert(0, 'x')"))  # the check itself
    assert _edits_sys_path(ast.parse("import sys\nsys.path += ['x']"))
    assert not _edits_sys_path(ast.parse("import sys\nprint(sys.path[0])"))
    scripts = sorted((ROOT / "scripts").glob("*.py")) + sorted((ROOT / "research").glob("*.py"))
    assert len(scripts) > 10
    editing = [p.relative_to(ROOT).as_posix() for p in scripts if _edits_sys_path(ast.parse(p.read_text()))]
    assert editing == []


def test_measure_texture_scores_with_the_package_module():
    from lap_model import texture_check

    measure = _script("measure_texture")
    assert measure.synthetic_scores is texture_check.synthetic_scores
    assert measure.reference_scores is texture_check.reference_scores


def _shipped_lineage() -> list[dict]:
    """The runs that built lap-default, as its weights file records them (oldest first, the last
    one being the shipped run itself)."""
    import json

    from safetensors import safe_open

    with safe_open(str(ROOT / "lap_model" / "weights" / "lap_default.safetensors"), "pt") as f:
        recipe = json.loads(f.metadata()["recipe"])
    last = {"run": "shipped", "run_config": recipe["run_config"], "progress": recipe["progress"]}
    return [*recipe["lineage"], last]


def test_build_default_model_follows_the_recipe_stored_in_the_shipped_weights(tmp_path):
    from lap_model.config import drop_retired_options, load_config, to_dict

    build = _script("build_default_model")
    lineage = _shipped_lineage()
    assert len(build.RECIPE) == len(lineage)
    for run, stored in zip(build.RECIPE, lineage, strict=True):
        resolved = to_dict(load_config(ROOT / run.config))
        for key, value in stored["run_config"].items():  # keys added to TrainConfig later keep defaults
            assert resolved["train"][key] == value, (run.config, key)
        if "loss" in stored:  # retired options, off in every run, are no config key now
            loss = drop_retired_options({"loss": stored["loss"]})["loss"]
            assert {k: resolved["model"]["loss"][k] for k in loss} == loss, run.config
        planned = sum(stage["steps"] for stage in stored["run_config"]["stages"])
        trained = stored["progress"]["global_step"]
        assert run.stop_at_step == (trained if trained < planned else None), run.config

    steps = build.commands(tmp_path, ship=True)
    grafts = [c for c in steps if c[1].endswith("graft_run.py")]
    trains = [c for c in steps if c[1:3] == ["-m", "lap_model.train"]]
    assert len(grafts) == 6 and len(trains) == 7 and steps[-1][1].endswith("ship_model.py")
    assert [c[-1] for c in grafts] == [str(tmp_path / r.name) for r in build.RECIPE[1:]]
    assert steps[-1].count("--after") == 6 and "--stop-at-step" in trains[2]
    (tmp_path / "prior_v5").mkdir()
    (tmp_path / "prior_v5" / "checkpoint.safetensors").write_bytes(b"")  # a run already under way
    resumed = build.commands(tmp_path, ship=False)
    assert len([c for c in resumed if c[1].endswith("graft_run.py")]) == 5
    assert not any(c[1].endswith("ship_model.py") for c in resumed)


def test_the_ict_test_set_is_path_traced_in_the_models_camera(tmp_path):
    """Cycles' photos show the rasteriser's head (same silhouette, same place) but not its shading,
    and both sets share one exact ground truth."""
    import os
    import subprocess
    import sys

    import numpy as np

    from lap_model.data.evalset import read_evalset

    env = dict(os.environ, BLENDER_USER_RESOURCES=str(tmp_path / "blender"), OMP_NUM_THREADS="1")
    for extra in ([], ["--raster"]):
        argv = [sys.executable, str(ROOT / "scripts" / "make_ict_testset.py"), str(tmp_path),
                "--identities", "1", "--photos", "2", *extra]  # fmt: skip
        subprocess.run(argv, check=True, env=env, capture_output=True)
    traced = list(read_evalset(tmp_path / "ict_pathtraced"))
    raster = list(read_evalset(tmp_path / "ict_raster"))
    assert len(traced) == len(raster) == 2
    for a, b in zip(traced, raster, strict=True):
        assert np.array_equal(a.depth, b.depth, equal_nan=True) and np.array_equal(a.mask, b.mask)
        face = a.mask
        diff = np.abs(a.image - b.image)[face].mean()
        corr = np.corrcoef(a.image[face].mean(-1), b.image[face].mean(-1))[0, 1]
        assert 0.01 < diff < 0.2 and corr > 0.6, (diff, corr)
        # The silhouette: where Cycles drew the head the image is not the backdrop the raster shows.
        ring = ~face & (np.abs(a.image - b.image).max(-1) > 0.15)
        assert ring.mean() < 0.08
