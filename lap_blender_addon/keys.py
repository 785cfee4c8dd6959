"""The names LAP Face gives the Blender data it builds, in one place: the custom-property keys stored on
each reconstruction's collection and the node names of its material, with small accessors.

The builder (:mod:`scene`) writes them; the re-render check, the export, the operators and the panel read
them.  A key is read here or through these constants, never typed again as a bare string.
"""

from __future__ import annotations

# -- custom properties on a reconstruction's collection ------------------------------------------------
MARKER = "lap_face"  # 1 on every collection LAP Face builds
FACE_OBJECT = "lap_face_object"
NORMAL_OBJECT = "lap_normal_object"  # image: object-space normals (the re-render check's shading)
CAMERA = "lap_camera"
SUN = "lap_sun"
WORLD = "lap_world"
ALBEDO = "lap_albedo"
RERENDER = "lap_rerender"  # image: the model's own rendering of the target photo
PHOTO_CROP = "lap_photo_crop"
MASK_VIEW = "lap_mask_view"
RESOLUTION = "lap_resolution"
FOV_DEG = "lap_fov_deg"
AMBIENT = "lap_ambient"
DIFFUSE = "lap_diffuse"
LIGHT_DIRECTION = "lap_light_direction"
ROTATION_DEG = "lap_rotation_deg"
TRANSLATION = "lap_translation"
MESH_SCALE = "lap_mesh_scale"
MODEL_ID = "lap_model_id"
MODEL_VERSION = "lap_model_version"
TARGET_PHOTO = "lap_target_photo"
CHECK_SSIM = "lap_check_ssim"  # written by the re-render check operator
CHECK_PSNR = "lap_check_psnr"

# Datablocks a .blend export carries beside the collection (they are not linked into it).
BLEND_EXTRAS = (WORLD, RERENDER, PHOTO_CROP, MASK_VIEW)

# -- node names in the face material ------------------------------------------------------------------
NODE_ALBEDO = "LAP Albedo"
NODE_NORMAL = "LAP Normal"


def is_reconstruction(coll) -> bool:
    """Whether ``coll`` is a collection LAP Face built."""
    return coll is not None and bool(coll.get(MARKER))


def material_node(obj, name: str):
    """The node ``name`` of ``obj``'s active material, or None."""
    mat = getattr(obj, "active_material", None)
    if mat is None or mat.node_tree is None:
        return None
    return mat.node_tree.nodes.get(name)


def set_check_scores(coll, ssim: float, psnr: float) -> None:
    """Store the re-render check's scores on the collection (the panel shows them)."""
    coll[CHECK_SSIM] = ssim
    coll[CHECK_PSNR] = psnr
