"""The skin atlas's two charts and the shapes they are laid on: the skull ellipsoid and the neck cylinder
of the template head (:mod:`head`), in template units (centimetres, y up, z toward the viewer).
"""

from __future__ import annotations

import numpy as np

# The skull ellipsoid (template units).  Chosen so that the forehead and the sides of the face
# continue smoothly into it and the head is ~20 cm long, ~16 cm wide, like an adult head.
SKULL_CENTRE = np.array([0.0, 1.0, -4.5])
SKULL_RADII = np.array([8.0, 11.0, 10.5])

NECK_AXIS_Z = -4.0
NECK_RADII = (5.8, 5.5)  # x, z
NECK_TOP, NECK_BOTTOM = -5.0, -26.0


# The skin atlas has two charts.  The head (face and skull) is star-shaped about the skull centre,
# so its spherical coordinates about that centre are one-to-one: u = azimuth (0.5 faces the camera,
# the seam u = 0 / 1 is at the back), v = polar angle (0 at the crown) in [0, HEAD_CHART_V].  The
# neck pokes out of the head and would overlap it, so it gets its own cylindrical chart below, and
# each ear a small spherical chart in the last strip.
HEAD_CHART_V = 0.78
NECK_CHART_V = 0.94


def head_chart_uv(points: np.ndarray) -> np.ndarray:
    """Skin-atlas coordinates (u, v) of template points on the face or skull."""
    d = points - SKULL_CENTRE
    azimuth = np.arctan2(d[:, 0], d[:, 2])
    polar = np.arctan2(np.hypot(d[:, 0], d[:, 2]), d[:, 1])
    return np.stack([0.5 + azimuth / (2 * np.pi), HEAD_CHART_V * polar / np.pi], axis=1)


def neck_chart_uv(points: np.ndarray) -> np.ndarray:
    """Skin-atlas coordinates (u, v) of template points on the neck cylinder."""
    azimuth = np.arctan2(points[:, 0], points[:, 2] - NECK_AXIS_Z)
    height = (NECK_TOP - points[:, 1]) / (NECK_TOP - NECK_BOTTOM)
    return np.stack(
        [0.5 + azimuth / (2 * np.pi), HEAD_CHART_V + (NECK_CHART_V - HEAD_CHART_V) * height], axis=1
    )


def on_skull(directions: np.ndarray) -> np.ndarray:
    return SKULL_CENTRE + directions * SKULL_RADII
