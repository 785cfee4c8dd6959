"""The head's low level of detail: a fixed sub-mesh of the template, closed, the same for everyone."""

from collections import defaultdict

import numpy as np
import pytest
import trimesh
from head_synthetic import random_person, synthetic_reconstruction

from lap_model.cli import reconstruct_parser
from lap_model.errors import ConfigError
from lap_model.flags import HEAD_DETAILS
from lap_model.head.build import build_head
from lap_model.head.export import write_head
from lap_model.head.lod import DETAILS, at_detail, low_mesh
from lap_model.head.template import MATERIALS, SKIN_PARTS, load_template


@pytest.fixture(scope="module")
def two_people():
    return [build_head(synthetic_reconstruction(*random_person(seed, {"jawOpen": 0.3})), 1.0, texture_size=32)
            for seed in (5, 6)]  # fmt: skip


def test_the_low_level_is_a_sub_mesh_of_the_template():
    template, low = load_template(), low_mesh()
    assert len(low.vertices) == 8502 and len(low.face_sizes) == 10466
    assert (np.diff(low.vertices) > 0).all() and low.vertices[-1] < template.num_vertices
    assert low.corner_verts.max() == len(low.vertices) - 1 and len(np.unique(low.corner_verts)) == 8502
    uvs_of = defaultdict(list)  # each template vertex's corner UVs (several on a UV seam)
    for vertex, uv in zip(template.corner_verts, template.head_corner_uvs, strict=True):
        uvs_of[int(vertex)].append(uv)
    gaps = [np.abs(np.array(uvs_of[int(low.vertices[v])]) - uv).max(1).min()
            for v, uv in zip(low.corner_verts, low.corner_uvs, strict=True)]  # fmt: skip
    assert max(gaps) == 0.0  # every corner keeps a UV its vertex has in the full head


def test_every_part_and_material_survives():
    template, low = load_template(), low_mesh()
    assert set(np.unique(low.face_part)) == set(range(len(template.part_names)))
    counts = np.bincount(low.material_slot, minlength=len(MATERIALS))
    assert (counts > 0).all()  # skin, sclera, iris, pupil, teeth, gums
    full = np.bincount(template.material_slots, minlength=len(MATERIALS))
    assert counts[3] >= 0.4 * full[3]  # the pupils keep polygons of their own


def low_skin_triangles() -> np.ndarray:
    template, low = load_template(), low_mesh()
    skin = np.isin(low.face_part, [template.part_names.index(n) for n in SKIN_PARTS])
    starts = np.concatenate([[0], np.cumsum(low.face_sizes)[:-1]])
    c = low.corner_verts
    tris = [[c[s], c[s + k], c[s + k + 1]]
            for s, n in zip(starts[skin], low.face_sizes[skin], strict=True) for k in range(1, n - 1)]
    return np.array(tris)


def test_the_low_skin_is_watertight_once_the_neck_is_capped():
    points = load_template().neutral[low_mesh().vertices]
    tris = low_skin_triangles()
    edges = np.concatenate([tris[:, [0, 1]], tris[:, [1, 2]], tris[:, [2, 0]]])
    key, count = np.unique(np.sort(edges, 1), axis=0, return_counts=True)
    assert count.max() == 2  # manifold
    open_edges = {tuple(e) for e in key[count == 1]}
    directed = [e for e in edges if tuple(sorted(e)) in open_edges]
    assert len(directed) == 29  # the neck cut, every other vertex of the full head's 54
    cap = np.array([[b, a, len(points)] for a, b in directed])
    centre = points[[v for e in directed for v in e]].mean(0)
    mesh = trimesh.Trimesh(np.vstack([points, centre]), np.vstack([tris, cap]), process=False)
    assert mesh.is_watertight and mesh.is_winding_consistent and mesh.volume > 0


def test_two_people_share_the_low_topology_and_keep_their_own_shape(two_people):
    a, b = (at_detail(h, "low") for h in two_people)
    assert a.detail == b.detail == "low"
    for name in ("face_sizes", "corner_verts", "corner_uvs", "face_part", "material_slot"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
    assert np.abs(a.vertices - b.vertices).max() > 0.01  # different people
    vertices = low_mesh().vertices
    for full, low in zip(two_people, (a, b), strict=True):
        np.testing.assert_array_equal(low.vertices, full.vertices[vertices])
        np.testing.assert_array_equal(low.shape_key_deltas, full.shape_key_deltas[:, vertices])
        assert low.texture is full.texture and low.shape_key_names == full.shape_key_names


def test_detail_names_and_refusals(two_people):
    assert HEAD_DETAILS == DETAILS  # the flags (which import no model) name the same levels
    head = two_people[0]
    assert at_detail(head, "full") is head
    with pytest.raises(ConfigError, match="unknown head detail 'medium'"):
        at_detail(head, "medium")
    with pytest.raises(ConfigError, match="no 'full' level"):
        at_detail(at_detail(head, "low"), "full")


def test_the_low_head_files_read_back(two_people, tmp_path):
    low = at_detail(two_people[0], "low")
    paths = write_head(low, tmp_path)
    mesh = trimesh.load(paths["head.obj"], process=False, force="mesh")
    assert len(np.unique(mesh.vertices.round(5), axis=0)) == 8502
    assert np.load(paths["head_shape_keys.npz"])["deltas"].shape == (51, 8502, 3)
    args = reconstruct_parser().parse_args(["a.png", "-o", "out", "--asset", "head", "--head-detail", "low"])
    assert args.head_detail == "low"
    assert reconstruct_parser().parse_args(["a.png", "-o", "out"]).head_detail == "full"
