"""Dataclasses that cross the public boundary (numpy arrays only, no torch, no bpy).

Conventions (shared by the renderer, the mesh builder and the Blender add-on):

* Images are float32 in [0, 1], shape (H, W, 3), row 0 at the top.
* The camera looks down +Z; image x grows right (+X), image y grows down (+Y).  A pixel (u, v) at
  depth z is the point ((u - c) / f * z, (v - c) / f * z, z) with c = (S - 1) / 2 and
  f = (S - 1) / (2 tan(fov / 2)).
* Depth is along the camera axis, in the model's units (the face is about 1 unit away; see
  ``RendererConfig``).  NaN marks "no face here" in every ``*_view`` map.
* Normals are unit vectors in camera space (x right, y down, z away from the camera), so a face
  looking at the camera has normals with negative z.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass(frozen=True)
class Light:
    ambient: float  # in [0, 1]
    diffuse: float  # in [0, 1]
    direction: tuple[float, float, float]  # unit vector, camera space, pointing from the surface to the light


@dataclass(frozen=True)
class View:
    rotation_deg: tuple[float, float, float]  # Euler angles about x (pitch), y (yaw), z (roll), applied X then Y then Z  # noqa: E501
    translation: tuple[float, float, float]  # in model units, applied after the rotation about (0, 0, rot_center)  # noqa: E501


@dataclass(frozen=True)
class Crop:
    """Where one photo's face crop lies in the original image."""

    path: str  # the photo's path ("<array i>" for arrays)
    box: tuple[int, int, int, int]  # (x0, y0, x1, y1) in original pixels; may extend past the image
    original_size: tuple[int, int]  # (width, height) after EXIF orientation
    crop_to_original: np.ndarray  # (3, 3) maps homogeneous crop pixels (u, v, 1) at crop size S to original pixels  # noqa: E501
    detected: bool  # False when detection was skipped (--no-detect)
    warnings: tuple[str, ...] = ()
    # MediaPipe's 478 landmarks (468 mesh + 10 iris): (u, v) pixel centres and w the relative depth on
    # the same pixel scale (smaller = nearer).  None when MediaPipe found none (or Haar was used).
    landmarks: np.ndarray | None = None  # (478, 3) float32, original pixels
    landmarks_crop: np.ndarray | None = None  # (478, 3) float32, pixels of the crop at the crop's size
    detector: str = "mediapipe"  # "mediapipe" | "haar" (fallback) | "none" (detect=False)


@dataclass(frozen=True)
class MeshArrays:
    """A displaced grid mesh.  Vertices in metres-like units, Blender-agnostic (camera convention above)."""

    vertices: np.ndarray  # (V, 3) float32, camera space scaled so the face is about `scale` wide
    quads: np.ndarray  # (F, 4) int32, counter-clockwise seen from the camera
    uvs: np.ndarray  # (V, 2) float32 in [0, 1], (0, 0) at the bottom-left of the albedo image
    grid_index: np.ndarray  # (V,) int64, index of each vertex in the flattened (rows, cols) grid
    grid_shape: tuple[int, int]
    # face_mesh (the artist-ready mesh) only: per-vertex feather (1 inside the face, 0 on the oval rim;
    # the back and sides of a closed mesh get 0).
    feather: np.ndarray | None = None  # (V,) float32
    scale: float = 1.0  # mesh units per model unit (both face_mesh and depth_to_mesh fill it)


@dataclass(frozen=True)
class Reconstruction:
    """Everything the model says about one target photo of a collection."""

    resolution: int  # R, the size of the personalised maps
    canonical_depth: np.ndarray  # (64, 64) float32, ID-consistent depth d_c (canonical frontal view)
    canonical_albedo: np.ndarray  # (64, 64, 3) float32 in [0, 1], a_c
    depth: np.ndarray  # (R, R) float32, personalised canonical depth d_t
    albedo: np.ndarray  # (R, R, 3) float32 in [0, 1], a_t
    normal: np.ndarray  # (R, R, 3) float32, unit normals of d_t in the canonical camera
    confidence: np.ndarray  # (R, R) float32, sigma of eq. 3 (lower = more confident)
    light: Light
    view: View
    depth_view: np.ndarray  # (R, R) float32, depth in the target photo's own view, NaN outside the face
    mask_view: np.ndarray  # (R, R) bool, where the re-rendering covers the photo
    rerender: np.ndarray  # (R, R, 3) float32, the model's re-rendering of the target crop
    shading: np.ndarray  # (R, R) float32, Lambertian shading of d_t under the light (canonical frame)
    image: np.ndarray  # (R, R, 3) float32, the target crop the model saw
    photo_weights: np.ndarray  # (N,) float32, mean aggregation weight of each photo, sums to 1
    target_index: int
    crops: tuple[Crop, ...]
    fov_deg: float
    rot_center_depth: float
    model_id: str
    model_version: str
    warnings: tuple[str, ...] = field(default_factory=tuple)
    # The model predicts the whole canonical grid (hair, wall and all).  The canonical frame is fixed by
    # the training framing, so a prior (the mean canonical face of the synthetic identities) says where
    # the face is; the mesh keeps these pixels.
    face_mask: np.ndarray | None = None  # (R, R) bool, canonical frame
    face_mask_view: np.ndarray | None = None  # (R, R) bool, the face region in the target photo's view
    # The MediaPipe landmark prior the model stood on (None for a model without it; docs/model.md).
    prior_depth: np.ndarray | None = None  # (64, 64) float32, aggregated canonical prior depth (extended)
    prior_mask: np.ndarray | None = None  # (64, 64) bool, where the landmark mesh itself lies
    prior_found: np.ndarray | None = None  # (N,) bool, False for photos that fell back to the mean face
    # The albedo texture (issue 10): from the photos (default) or the network's a_t, upsampled.  Its UV
    # space is the canonical frame at any size T (texel i covers canonical R-pixels [i R/T, (i+1) R/T)).
    texture: np.ndarray | None = None  # (T, T, 3) float32 in [0, 1], what albedo.png and the material show
    texture_source: str = "model"  # "photos" | "model"
    texture_coverage: np.ndarray | None = None  # (T, T) float32 in [0, 1], seen by a photo or its mirror
    texture_normal: np.ndarray | None = None  # (G, G, 3) float32 surface normals, G = min(T, 2R)
    texture_photos: tuple[int, ...] = ()  # the photos the texture was made from (texture_exclude left out)
    views: tuple[View, ...] = ()  # every photo's view (predicted, or collection-fitted), held-out included
    lights: tuple[Light, ...] = ()  # every photo's light (predicted, or collection-fitted)
    # the collection fit's photometric error (mean absolute, per channel) before and after; None: no fit
    fit_error: tuple[float, float] | None = None
    # seconds per stage of the call that made it ("load model", "load photos", "detect", "model"),
    # shared by every target of one reconstruct_all call
    timings: dict[str, float] = field(default_factory=dict)
