"""Settings of LAP Face, stored on each scene as ``scene.lap`` (saved with the .blend).

Inputs: the photo list and its target, the output resolution, mesh density, depth scale, refinement
steps, device, and the texture (from the photos or the network, its size, how hard the photos' grain
is filtered).  Outputs of the last finished reconstruction (aggregation weight, crop and warnings
of each photo) are stored here too and shown read-only by the panel; only a finished job writes them.
"""

from __future__ import annotations

import bpy
from bpy.props import (
    BoolProperty,
    CollectionProperty,
    EnumProperty,
    FloatProperty,
    IntProperty,
    IntVectorProperty,
    PointerProperty,
    StringProperty,
)

from lap_model.config import SUPPORTED_TARGET_SIZES, ReconstructOptions  # plain dataclasses: no PyTorch

from .preferences import DEVICE_ITEMS

DEFAULTS = ReconstructOptions()  # the one home of the reconstruction's defaults

WARNING_SEPARATOR = "\n"  # between warnings stored in one StringProperty (a warning may contain "; ")


def join_warnings(warnings) -> str:
    """Warnings as one StringProperty value; :func:`split_warnings` gives them back."""
    return WARNING_SEPARATOR.join(warnings)


def split_warnings(text: str) -> list[str]:
    """The warnings stored by :func:`join_warnings` (none for an empty string)."""
    return [w for w in text.split(WARNING_SEPARATOR) if w]


_RESOLUTION_NOTES = {64: "fastest", 256: "most detail, slowest"}
RESOLUTION_ITEMS = tuple(
    (str(size), f"{size} px", f"{size} x {size} maps: "
     + ("the default" if size == DEFAULTS.resolution else _RESOLUTION_NOTES.get(size, "")))
    for size in SUPPORTED_TARGET_SIZES
)  # fmt: skip

# Every n-th row and column of the depth map becomes a vertex row / column.
DENSITY_STEPS = {"FULL": 1, "HALF": 2, "QUARTER": 4}
DENSITY_ITEMS = (
    ("FULL", "Full", "One vertex per depth pixel"),
    ("HALF", "Half", "One vertex per 2 x 2 depth pixels"),
    ("QUARTER", "Quarter", "One vertex per 4 x 4 depth pixels"),
)

TEXTURE_SOURCE_ITEMS = (
    ("PHOTOS", "Photos", "The albedo taken from the photos themselves, de-lit and blended (sharp, like the "
     "person)"),
    ("MODEL", "Model", "The network's own albedo, upsampled (smooth)"),
)
TEXTURE_SIZE_ITEMS = tuple(
    (str(size), f"{size} px",
     f"{size} x {size} albedo texture" + (": the default" if size == DEFAULTS.texture_size else ""))
    for size in (256, 512, 1024, 2048)
)
# The model's defaults (lap_model.phototexture.project.DENOISE_STRENGTH and phototexture.MAX_DENOISE),
# repeated here so that enabling the add-on does not import PyTorch; a test keeps them equal.
DEFAULT_TEXTURE_DENOISE = 2.0
MAX_TEXTURE_DENOISE = 8.0

ASSET_ITEMS = (
    ("FACE", "Face Relief", "The displaced face grid, cut along the face oval"),
    ("HEAD", "Full Head", "A full head on one fixed topology (ICT-FaceKit): skull, ears, neck, eyes, "
     "51 ARKit shape keys, the texture baked into its UVs"),
    ("BOTH", "Both", "The face relief and the full head, overlaid"),
)
HEAD_EXPRESSION_ITEMS = (
    ("PHOTO", "Photo Expression", "The head's shape keys set to the target photo's expression"),
    ("NEUTRAL", "Neutral", "Every shape key at 0: the neutral head"),
)
HEAD_DETAIL_ITEMS = (
    ("FULL", "Full", "The template's full mesh: 24,591 vertices"),
    ("LOW", "Low", "A fixed sub-mesh of the template: 8,502 vertices, the same for every person"),
)
SCENE_DEVICE_ITEMS = (
    ("DEFAULT", "Preferences Default", "Use the device chosen in the add-on preferences"),
    *DEVICE_ITEMS,
)


def _choice(name: str, description: str, items, default: str):
    """An EnumProperty of ``items``: every choice of the panel is named, described and defaulted alike."""
    return EnumProperty(name=name, description=description, items=items, default=default)


def _photo_index(photo) -> int:
    """Index of a LAP_PG_photo inside ``scene.lap.photos`` (from its RNA path ``lap.photos[i]``)."""
    path = photo.path_from_id()
    return int(path[path.rindex("[") + 1 : path.rindex("]")])


def _get_is_target(self) -> bool:
    return self.id_data.lap.target_index == _photo_index(self)


def _set_is_target(self, value: bool) -> None:
    # A radio button: turning one photo on moves the target to it; turning it off is ignored,
    # because a reconstruction always has exactly one target photo.
    if value:
        self.id_data.lap.target_index = _photo_index(self)


class LAP_PG_photo(bpy.types.PropertyGroup):
    """One photo of the collection (``name`` is its file name, shown in the list)."""

    filepath: StringProperty(name="File", description="Path of the photo", subtype="FILE_PATH")
    is_target: BoolProperty(
        name="Target",
        description="Reconstruct this photo's personalised face (the others only help the aggregation)",
        get=_get_is_target,
        set=_set_is_target,
    )
    # Results of the last finished reconstruction (read-only in the UI).
    has_result: BoolProperty(name="Has Result", default=False)
    weight: FloatProperty(
        name="Weight",
        description="Mean aggregation weight the model gave this photo (all sum to 1)",
        default=0.0,
        min=0.0,
        max=1.0,
        subtype="FACTOR",
    )
    crop_box: IntVectorProperty(
        name="Crop",
        description="Face crop (x0, y0, x1, y1) in the photo's pixels",
        size=4,
        default=(0, 0, 0, 0),
    )
    detected: BoolProperty(name="Detected", description="The face detector found the face", default=False)
    warnings: StringProperty(name="Warnings", description="What the model noticed about this photo")


class LAP_PG_settings(bpy.types.PropertyGroup):
    photos: CollectionProperty(type=LAP_PG_photo, name="Photos")
    active_photo_index: IntProperty(name="Active Photo", default=0, min=0)
    target_index: IntProperty(
        name="Target Photo", description="Index of the photo whose face is reconstructed", default=0, min=0
    )
    resolution: _choice(
        "Resolution", "Size of the depth and albedo maps", RESOLUTION_ITEMS, str(DEFAULTS.resolution)
    )
    mesh_density: _choice("Mesh Density", "How many depth pixels become vertices", DENSITY_ITEMS, "FULL")
    depth_scale: FloatProperty(
        name="Depth Scale",
        description="Exaggerate (> 1) or flatten (< 1) the relief around the face's "
        "median depth; 1 keeps the model's shape",
        default=1.0,
        min=0.0,
        soft_min=0.25,
        soft_max=3.0,
        max=10.0,
    )
    refine_steps: IntProperty(
        name="Refinement Steps",
        description="Optimiser steps fitting the model to these photos "
        "(0 = feed-forward only; each step costs about one model evaluation). With the shipped "
        "model this lowers depth accuracy so far (docs/reconstruct.md)",
        default=0,
        min=0,
        soft_max=100,
        max=1000,
    )
    collection_fit: BoolProperty(
        name="Fit to All Photos",
        description="With 3 photos or more, fit the face's shape, and each photo's view and light, to "
        "every photo after the model has run (a few seconds; more accurate depth, docs/model.md)",
        default=True,
    )
    asset: _choice("Asset", "What the reconstruction builds", ASSET_ITEMS, "FACE")
    head_expression: _choice("Expression", "What the head's shape keys show", HEAD_EXPRESSION_ITEMS, "PHOTO")
    head_detail: _choice("Detail", "The head's level of detail", HEAD_DETAIL_ITEMS, "FULL")
    texture_source: _choice("Texture", "Where the face's albedo comes from", TEXTURE_SOURCE_ITEMS, "PHOTOS")
    texture_size: _choice(
        "Texture Size", "Side of the photo texture", TEXTURE_SIZE_ITEMS, str(DEFAULTS.texture_size)
    )
    texture_denoise: FloatProperty(
        name="Denoise Photos",
        description="How hard each photo's sensor grain is filtered out before it is projected into the "
        "texture, in multiples of the noise measured in that photo (0 keeps the grain)",
        default=DEFAULT_TEXTURE_DENOISE,
        min=0.0,
        max=MAX_TEXTURE_DENOISE,
        soft_max=4.0,
    )
    detect: BoolProperty(
        name="Detect Face",
        description="Find and crop the face; off: the photo is already a square face crop",
        default=True,
    )
    device: _choice("Device", "Where the model runs", SCENE_DEVICE_ITEMS, "DEFAULT")
    normal_map: BoolProperty(
        name="Normal Map",
        description="Add a tangent-space normal map of the model's normals to the material "
        "(restores detail on Half / Quarter density meshes)",
        default=False,
    )
    set_camera: BoolProperty(
        name="Make Camera Active",
        description="Make the new camera the scene camera and give the render a "
        "square resolution, so rendering reproduces the photo's framing",
        default=True,
    )
    set_world: BoolProperty(
        name="Set World",
        description="Give the scene a new world whose light is the model's ambient term "
        "(the previous world is kept in the file)",
        default=True,
    )
    # Results of the last finished reconstruction.
    last_collection: StringProperty(
        name="Last Result", description="Collection built by the last reconstruction"
    )
    warnings: StringProperty(name="Warnings", description="Warnings of the last reconstruction")


classes = (LAP_PG_photo, LAP_PG_settings)


def register_properties() -> None:
    bpy.types.Scene.lap = PointerProperty(type=LAP_PG_settings, name="LAP Face")


def unregister_properties() -> None:
    del bpy.types.Scene.lap
