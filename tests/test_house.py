"""House rules that hold for both packages: short functions, short modules, one pinhole, no import
loop, a runtime apart from training and research, no use of another module's private name.

The length rules reuse ``scripts/check_house.py`` and the import rules ``scripts/check_imports.py``
(which print the same lists for a developer).
"""

import ast
import importlib.util
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
FUNCTION_LINES = 50
MODULE_LINES = 350
# The pinhole focal length from the field of view is computed in one module; everyone else asks it.
PINHOLE_MODULES = {"lap_model/camera.py"}


def _script(name: str):
    """A module of ``scripts/`` (not a package), loaded from its file."""
    spec = importlib.util.spec_from_file_location(name, ROOT / "scripts" / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _check_house():
    return _script("check_house")


def test_no_function_is_over_the_limit():
    assert _check_house().long_functions_everywhere(FUNCTION_LINES) == []


def test_no_module_is_over_the_limit():
    assert _check_house().long_modules(MODULE_LINES) == {}


def _tan_calls(path: Path) -> list[int]:
    """Lines of ``tan(...)`` calls (``np.tan``, ``math.tan``, ``torch.tan``, a bare ``tan``) in code;
    docstrings and comments, which may state the formula, do not count."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    return [
        node.lineno
        for node in ast.walk(tree)
        if isinstance(node, ast.Call)
        and (getattr(node.func, "attr", None) == "tan" or getattr(node.func, "id", None) == "tan")
    ]


def test_the_pinhole_focal_length_is_computed_in_one_module():
    # The torch renderer takes its focal length from lap_model.camera too, so it needs no exception.
    found = {}
    for path in _check_house().package_files():
        rel = path.relative_to(ROOT).as_posix()
        lines = _tan_calls(path)
        if lines and rel not in PINHOLE_MODULES:
            found[rel] = lines
    assert found == {}, "use lap_model.camera.focal_length / tan_half_fov"


def test_the_tan_rule_sees_a_copy(tmp_path):
    # The rule above is only worth something if it finds a copy of the formula (and skips the prose).
    sample = tmp_path / "copy.py"
    prose = '"""f = (S - 1) / (2 tan(fov / 2))"""\n'
    sample.write_text(prose + "f = (s - 1) / (2.0 * np.tan(np.radians(fov) / 2.0))\n")
    assert _tan_calls(sample) == [2]


# ---------------------------------------------------------------------------------------------------
# The import graph (scripts/check_imports.py): read from the source, imports inside functions included

KNOWN_LOOPS: list = []  # none: a loop that appears must be broken, not listed


def _check_imports():
    return _script("check_imports")


def test_the_packages_have_no_import_loop():
    assert _check_imports().import_loops() == KNOWN_LOOPS


def test_the_loop_finder_sees_a_loop_made_inside_a_function(tmp_path, monkeypatch):
    # a lazy import (inside a function) closes a loop just as a top-level one does
    checker = _check_imports()
    package = tmp_path / "lap_model"
    package.mkdir()
    (package / "__init__.py").write_text("")
    (package / "a.py").write_text("from . import b\n")
    (package / "b.py").write_text("def f():\n    from .a import g\n")
    (package / "c.py").write_text("from .b import f\n")
    monkeypatch.setattr(checker, "ROOT", tmp_path)
    monkeypatch.setattr(checker, "PACKAGES", ("lap_model",))
    checker.package_modules.cache_clear()
    checker.import_graph.cache_clear()
    assert checker.import_loops() == [["lap_model.a", "lap_model.b"]]


def test_the_runtime_reaches_no_training_data_generation_or_evaluation():
    # the shipped path, followed through every import (inside functions too)
    assert _check_imports().runtime_leaks() == []


def test_importing_the_runtime_loads_no_training_data_generation_or_evaluation():
    # and at run time: what importing the API, the command line and the add-on's model side loads
    code = (
        "import sys, lap_model.reconstruct, lap_model.cli, lap_model.export, lap_model.head.build, "
        "lap_model.head.export, lap_model.flags, lap_model.inference.stages; "
        "print(sorted(m for m in sys.modules if m.startswith(('lap_model.data', 'lap_model.training', "
        "'lap_model.train', 'lap_model.evaluate', 'lap_model.compare', 'research'))))"
    )
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, env=env)
    assert out.stdout.strip() == "[]"


def test_no_module_uses_another_modules_private_name():
    assert _check_imports().private_uses_everywhere() == []


def test_the_private_name_rule_sees_both_forms(tmp_path, monkeypatch):
    checker = _check_imports()
    checker.package_modules()  # the real packages' modules: ``from lap_model import reconstruct`` is one
    sample = tmp_path / "tests" / "test_x.py"
    sample.parent.mkdir()
    sample.write_text(
        "from lap_model.reconstruct import _predict, load_model\n"
        "from lap_model import reconstruct\n"
        "import lap_model.inference.conversion as conv\n"
        "reconstruct._prior_labels(1)\nconv._view(2)\nreconstruct.__all__\n"
    )
    monkeypatch.setattr(checker, "ROOT", tmp_path)
    assert checker.private_uses(sample) == [
        "tests/test_x.py:1 lap_model.reconstruct._predict",
        "tests/test_x.py:4 lap_model.reconstruct._prior_labels",
        "tests/test_x.py:5 lap_model.inference.conversion._view",
    ]
