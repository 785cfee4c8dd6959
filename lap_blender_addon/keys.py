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
HEAD_OBJECT = "lap_head_object"  # the full head (issue 21), when the asset asked for one
HEAD_ALBEDO = "lap_head_albedo"  # image: the head's baked skin atlas
HEAD_EYES = "lap_head_eyes"  # image: the head's eye texture (sclera, iris and pupil materials)
ASSET = "lap_asset"  # "face" | "head" | "both": what the reconstruction built
TEXTURE_SOURCE = "lap_texture_source"  # "photos" or "model": what the re-render check judges against
CHECK_SSIM = "lap_check_ssim"  # written by the re-render check operator: against the model's rendering
CHECK_PSNR = "lap_check_psnr"
CHECK_PHOTO_SSIM = "lap_check_photo_ssim"  # written by the re-render check itself: against the photo
CHECK_PHOTO_PSNR = "lap_check_photo_psnr"

# -- on an image ------------------------------------------------------------------------------------
PACKED_BMP = "lap_packed_bmp"  # packed as BMP by the build; repacked as PNG before a save or an export

# Datablocks a .blend export carries beside the collection (they are not linked into it).
BLEND_EXTRAS = (WORLD, RERENDER, PHOTO_CROP, MASK_VIEW)

# -- names inside the face mesh and its material -------------------------------------------------------
FEATHER = "lap_feather"  # point attribute: 1 inside the face, 0 on the oval rim
UV_MAP = "UVMap"  # the mesh's UV map, which the normal map node names
NODE_ALBEDO = "LAP Albedo"
NODE_NORMAL = "LAP Normal"
NODE_EYES = "LAP Eyes"
HEAD_EXPRESSION = "lap_head_expression"  # object property: "PHOTO" or "NEUTRAL", what the shape keys show


def is_reconstruction(coll) -> bool:
    """Whether ``coll`` is a collection LAP Face built."""
    return coll is not None and bool(coll.get(MARKER))


def material_node(obj, name: str):
    """The node ``name`` of ``obj``'s active material, or None."""
    return material_node_of(getattr(obj, "active_material", None), name)


def material_node_of(mat, name: str):
    """The node ``name`` of material ``mat``, or None."""
    if mat is None or mat.node_tree is None:
        return None
    return mat.node_tree.nodes.get(name)


def set_check_scores(coll, ssim: float, psnr: float) -> None:
    """Store the re-render check's scores against the model's rendering (the panel shows them)."""
    coll[CHECK_SSIM] = ssim
    coll[CHECK_PSNR] = psnr


def set_photo_check_scores(coll, ssim: float, psnr: float) -> None:
    """Store the re-render check's scores against the photo crop (the panel shows them)."""
    coll[CHECK_PHOTO_SSIM] = float(ssim)
    coll[CHECK_PHOTO_PSNR] = float(psnr)


def check_scores(coll, photo: bool = False) -> tuple[float, float] | None:
    """(SSIM, PSNR) the re-render check stored (``photo``: against the photo), or None before a check."""
    ssim, psnr = (CHECK_PHOTO_SSIM, CHECK_PHOTO_PSNR) if photo else (CHECK_SSIM, CHECK_PSNR)
    if ssim not in coll:
        return None
    return float(coll[ssim]), float(coll[psnr])
