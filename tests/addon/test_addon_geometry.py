"""The camera convention: model (+Z forward, x right, y down) -> Blender, checked against Blender itself."""

import math

import bpy
import numpy as np
import pytest
from bpy_extras.object_utils import world_to_camera_view
from mathutils import Matrix, Vector

from lap_blender_addon import geometry

CASES = [((0, 0, 0), (0, 0, 0)), ((10, -25, 5), (0.03, -0.02, 0.0)), ((-30, 40, -12), (-0.05, 0.04, 0.01))]


def test_world_frame_is_a_proper_rotation_face_looks_along_minus_y():
    m = geometry.M_MODEL_TO_WORLD
    assert np.isclose(np.linalg.det(m), 1.0)
    # the camera looks along +Z (model); the face's normals point back at it (-Z) -> -Y in Blender
    np.testing.assert_allclose(geometry.direction_to_world((0, 0, -1)), (0, -1, 0))
    np.testing.assert_allclose(geometry.direction_to_world((0, -1, 0)), (0, 0, 1))  # image up -> Blender up


@pytest.mark.parametrize("rotation,translation", CASES)
def test_blender_camera_projects_like_the_model(rotation, translation):
    """A Blender camera placed by camera_matrix_world with blender_fov sees every canonical point at the
    pixel where the model's view transform + pinhole put it."""
    size, fov, rot_center, scale = 128, 10.0, 1.0, 1.4
    cam_data = bpy.data.cameras.new("c")
    cam_data.lens_unit = "FOV"
    cam_data.sensor_fit = "VERTICAL"
    cam_data.angle = geometry.blender_fov(fov, size)
    cam = bpy.data.objects.new("c", cam_data)
    bpy.context.scene.collection.objects.link(cam)
    cam.matrix_world = Matrix(geometry.camera_matrix_world(rotation, translation, rot_center, scale).tolist())
    scene = bpy.context.scene
    scene.render.resolution_x = scene.render.resolution_y = size
    scene.render.resolution_percentage = 100
    bpy.context.view_layer.update()

    rng = np.random.default_rng(0)
    pts = np.stack(
        [rng.uniform(-0.06, 0.06, 50), rng.uniform(-0.06, 0.06, 50), rng.uniform(0.94, 1.06, 50)], -1
    )
    u, v, z = geometry.project_to_view(pts, rotation, translation, rot_center, fov, size)
    world = geometry.model_to_world(pts * scale, rot_center * scale)
    for i, p in enumerate(world):
        ndc = world_to_camera_view(scene, cam, Vector(p))
        # Blender: x from the left edge, y from the bottom edge, in [0, 1] over the pixel edges
        bu = ndc.x * size - 0.5
        bv = (1.0 - ndc.y) * size - 0.5
        assert abs(bu - u[i]) < 1e-3 and abs(bv - v[i]) < 1e-3, (i, bu, u[i], bv, v[i])
        assert np.isclose(ndc.z, z[i] * scale, rtol=1e-4)  # distance along the view axis, mesh units


def test_blender_fov_spans_pixel_edges():
    # the model's centre of the last pixel is at tan(fov / 2); Blender's edge is half a pixel further
    s, fov = 64, 10.0
    f_model = (s - 1) / (2 * math.tan(math.radians(fov) / 2))
    assert math.isclose(s / 2 / math.tan(geometry.blender_fov(fov, s) / 2), f_model, rel_tol=1e-12)


def test_canonical_mask_keeps_points_that_land_in_the_face_region():
    size = 32
    depth = np.full((size, size), 1.0, np.float32)
    mask_view = np.zeros((size, size), bool)
    mask_view[8:24, 8:24] = True
    m = geometry.canonical_mask(depth, mask_view, (0, 0, 0), (0, 0, 0), 1.0, 10.0)
    np.testing.assert_array_equal(m, mask_view)  # frontal view: the same pixels
    # shift the view right by 4 px worth of translation: the kept canonical pixels move left by 4
    f = (size - 1) / (2 * math.tan(math.radians(10) / 2))
    m2 = geometry.canonical_mask(depth, mask_view, (0, 0, 0), (4 / f, 0, 0), 1.0, 10.0)
    np.testing.assert_array_equal(m2[:, 4:20], mask_view[:, 8:24])
    assert not m2[:, 20:].any()


def test_scale_relief_keeps_median_and_scales_deviation():
    d = np.array([[0.9, 1.0], [1.0, 1.1]], np.float32)
    out = geometry.scale_relief(d, np.ones_like(d, bool), 2.0)
    np.testing.assert_allclose(out, [[0.8, 1.0], [1.0, 1.2]], atol=1e-6)


def test_tangent_normal_map_is_flat_where_the_mesh_carries_the_normals():
    from synthetic import face_depth, normals_of

    depth = face_depth(64)
    nm = geometry.tangent_normal_map(depth, normals_of(depth), 10.0, step=1)
    inner = nm[8:-8, 8:-8].reshape(-1, 3) * 2 - 1
    assert np.median(inner[:, 2]) > 0.99  # (0, 0, 1) in tangent space
    coarse = geometry.tangent_normal_map(depth, normals_of(depth), 10.0, step=8) * 2 - 1
    assert np.all(coarse[..., 2] > 0)  # always facing out of the surface
