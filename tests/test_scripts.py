"""The developer scripts' own functions (the scripts are run by hand; their maths is tested here), and
that each runs as ``python scripts/x.py`` against the installed package, never editing ``sys.path``."""

import ast
import importlib.util
from pathlib import Path

import numpy as np
import torch

ROOT = Path(__file__).resolve().parents[1]


def _script(name: str):
    spec = importlib.util.spec_from_file_location(name, ROOT / "scripts" / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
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
