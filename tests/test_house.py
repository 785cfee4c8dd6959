"""House rules that hold for both packages: short functions, short modules, one pinhole.

The length rules reuse ``scripts/check_house.py`` (which prints the same lists for a developer).
"""

import ast
import importlib.util
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
FUNCTION_LINES = 60
MODULE_LINES = 400
# The pinhole focal length from the field of view is computed in one module; everyone else asks it.
PINHOLE_MODULES = {"lap_model/camera.py"}


def _check_house():
    spec = importlib.util.spec_from_file_location("check_house", ROOT / "scripts" / "check_house.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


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
