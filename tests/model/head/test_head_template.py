"""The vendored head template: its parts, its closed skin, its ARKit mapping and its landmarks."""

import numpy as np
import trimesh

from lap_model.head import arkit
from lap_model.head.correspondence import apply_similarity, sample, similarity
from lap_model.head.template import ASSET, SKIN_PARTS, load_template


def test_asset_is_compact_and_complete():
    template = load_template()
    assert ASSET.stat().st_size < 30 * 2**20
    assert template.num_vertices == 14062 + 2977 + 4412 + 2 * 1570  # skin, gums and tongue, teeth, eyes
    assert template.identity.shape == (100, template.num_vertices, 3)
    assert template.expression.shape == (53, template.num_vertices, 3)
    assert set(np.unique(template.face_sizes)) == {3, 4}
    assert (template.face_sizes == 4).mean() > 0.9  # mostly quads
    counts = np.bincount(template.vertex_part, minlength=len(template.part_names))
    assert counts[:5].tolist() == [9409, 1839, 2046, 384, 384]


def neck_capped(template):
    """The skin's triangles with the one open loop (the neck cut) closed by a fan to its centroid."""
    tris = template.triangles(SKIN_PARTS)
    edges = np.concatenate([tris[:, [0, 1]], tris[:, [1, 2]], tris[:, [2, 0]]])
    key, count = np.unique(np.sort(edges, 1), axis=0, return_counts=True)
    open_edges = {tuple(e) for e in key[count == 1]}
    directed = [e for e in edges if tuple(sorted(e)) in open_edges]  # each open edge once, with its winding
    centre = len(template.neutral)
    cap = np.array([[b, a, centre] for a, b in directed])
    points = np.vstack([template.neutral, template.neutral[[v for e in directed for v in e]].mean(0)])
    return trimesh.Trimesh(points, np.vstack([tris, cap]), process=False), len(directed)


def test_skin_is_watertight_once_the_neck_is_capped():
    template = load_template()
    open_mesh = trimesh.Trimesh(template.neutral, template.triangles(SKIN_PARTS), process=False)
    assert not open_mesh.is_watertight
    mesh, loop = neck_capped(template)
    assert loop == 54
    assert mesh.is_watertight
    assert mesh.is_winding_consistent


def test_arkit_names_cover_every_ict_shape():
    template = load_template()
    names = arkit.shape_key_names()
    assert len(arkit.ARKIT_NAMES) == 52 and len(names) == 51 and "tongueOut" not in names
    used = sorted(n for a in names for n in arkit.ict_names(a))
    assert used == sorted(template.expression_names)
    assert arkit.ict_names("browInnerUp") == ("browInnerUp_L", "browInnerUp_R")
    assert arkit.ict_names("eyeBlinkLeft") == ("eyeBlink_L",)
    assert arkit.ict_names("jawLeft") == ("jawLeft",)
    deltas = arkit.arkit_deltas(template.expression, template.expression_names)
    i = template.expression_names.index
    both = template.expression[i("cheekPuff_L")] + template.expression[i("cheekPuff_R")]
    np.testing.assert_allclose(deltas[names.index("cheekPuff")], both)
    jaw = np.abs(deltas[names.index("jawOpen")]).max(1)
    assert jaw[template.part_mask(("face",))].max() > 2.0  # centimetres: the jaw really opens


def test_mediapipe_landmarks_sit_on_the_face_where_mediapipe_puts_them():
    from lap_model.head.template import load_template as load

    template = load()
    canonical = np.load(ASSET.parents[2] / "data" / "assets" / "canonical_face_mesh.npz")["vertices"]
    points = sample(template.neutral, template.mediapipe_triangles, template.mediapipe_barycentric)
    s, rot, t = similarity(points, canonical)
    error = np.linalg.norm(apply_similarity(points, s, rot, t) - canonical, axis=1)
    assert np.median(error) < 0.25 and error.max() < 1.0  # centimetres
    assert np.isin(template.mediapipe_triangles, np.flatnonzero(template.part_mask(("face",)))).all()
    np.testing.assert_allclose(template.mediapipe_barycentric.sum(1), 1.0, atol=1e-6)


def imported_modules(path):
    """The module names a source file imports (relative ones with their leading dots)."""
    import ast

    out = []
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom):
            out.append("." * node.level + (node.module or ""))
        elif isinstance(node, ast.Import):
            out += [a.name for a in node.names]
    return out


def test_the_head_package_imports_no_blender_training_or_generator():
    from pathlib import Path

    import lap_model.head

    for path in Path(lap_model.head.__file__).parent.glob("*.py"):
        for name in imported_modules(path):
            assert not name.startswith(("bpy", "mathutils", "torch")), (path.name, name)
            parts = name.lstrip(".").split(".")
            relative_data = name.startswith(".") and parts[0] == "data"
            assert "training" not in parts and not relative_data, (path.name, name)
            assert not name.startswith("lap_model.data"), (path.name, name)
