"""The ears of the template head (:mod:`head`): closed shells of flattened ellipsoids, in template units.

Flattened ellipsoids behind the face oval's side points (an adult ear is ~6 cm tall, ~3 cm wide,
~2 cm out from the head), with radii along the ear's (normal, height, width) axes.
"""

from __future__ import annotations

import numpy as np

EAR_CENTRE = np.array([8.1, 0.4, -4.2])  # the subject's left ear; the right one is mirrored
EAR_RADII = np.array([0.55, 3.0, 1.6])
EAR_TURN_DEG = 25.0  # the ear faces sideways and a little forward
EAR_TILT_DEG = 15.0  # its top leans back
EAR_RINGS, EAR_SEGMENTS = 7, 12


def ear_points(side: float, chart_v: float) -> tuple[np.ndarray, np.ndarray]:
    """(points (n, 3), chart uv (n, 2)) of one ear; ``side`` = +1 for the subject's left, -1 right.

    The ear's chart is the atlas strip below v = ``chart_v``, the left half for the right ear."""
    lat = np.linspace(0.0, np.pi, EAR_RINGS + 2)[1:-1]
    lon = np.linspace(0.0, 2 * np.pi, EAR_SEGMENTS, endpoint=False)
    lat_g, lon_g = np.meshgrid(lat, lon, indexing="ij")
    local = np.stack(
        [np.sin(lat_g) * np.cos(lon_g), np.cos(lat_g), np.sin(lat_g) * np.sin(lon_g)], -1
    ).reshape(-1, 3)
    local = np.concatenate([[[0, 1, 0]], local, [[0, -1, 0]]]) * EAR_RADII  # poles close the shell
    turn, tilt = np.radians(EAR_TURN_DEG), np.radians(EAR_TILT_DEG)
    # local axes: x = outward normal, y = up, z = toward the face; turn about y, then tilt about x.
    normal = np.array([np.cos(turn), 0.0, np.sin(turn)])
    ahead = np.array([-np.sin(turn), 0.0, np.cos(turn)])
    vertical = np.array([0.0, 1.0, 0.0])
    up = np.cos(tilt) * vertical - np.sin(tilt) * ahead
    forward = np.sin(tilt) * vertical + np.cos(tilt) * ahead
    pts = local[:, :1] * normal + local[:, 1:2] * up + local[:, 2:3] * forward + EAR_CENTRE
    pts[:, 0] *= side
    uv = np.stack([(local[:, 2] / EAR_RADII[2] + 1) / 2, (1 - local[:, 1] / EAR_RADII[1]) / 2], 1)
    u0 = 0.0 if side < 0 else 0.5
    uv = np.stack(
        [u0 + 0.45 * uv[:, 0] + 0.025, chart_v + (1 - chart_v) * np.clip(uv[:, 1], 0, 1)], 1
    )
    return pts, uv


def ear_triangles() -> np.ndarray:
    """Triangles of the ear shell (pole, rings of EAR_SEGMENTS, pole), unoriented."""
    tris = []
    ring = lambda r, k: 1 + r * EAR_SEGMENTS + (k % EAR_SEGMENTS)  # noqa: E731
    last = 1 + EAR_RINGS * EAR_SEGMENTS
    for k in range(EAR_SEGMENTS):
        tris.append((0, ring(0, k), ring(0, k + 1)))
        tris.append((last, ring(EAR_RINGS - 1, k + 1), ring(EAR_RINGS - 1, k)))
        for r in range(EAR_RINGS - 1):
            tris.append((ring(r, k), ring(r + 1, k), ring(r + 1, k + 1)))
            tris.append((ring(r, k), ring(r + 1, k + 1), ring(r, k + 1)))
    return np.array(tris, np.int64)
