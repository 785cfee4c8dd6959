"""A contact sheet of synthetic identities: what the model will be trained on, at a glance.

For each identity: its canonical albedo and depth, then its photos above their depth maps (and,
for the first identity, the region labels).  A last pair of rows shows the same photos of one
identity at difficulty 0 and at difficulty 1.
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from .texture import REGION_BACKGROUND, REGION_BROWS, REGION_EYES, REGION_MOUTH, REGION_SKIN

REGION_COLOURS = {
    REGION_BACKGROUND: (0.0, 0.0, 0.0),
    REGION_SKIN: (0.85, 0.65, 0.5),
    REGION_EYES: (0.2, 0.5, 1.0),
    REGION_BROWS: (0.4, 0.2, 0.0),
    REGION_MOUTH: (1.0, 0.15, 0.2),
}
LABEL_HEIGHT = 14


def depth_to_image(depth: np.ndarray) -> np.ndarray:
    """Depth (NaN off the face) as grey, nearer = brighter, each map stretched to its own range."""
    out = np.zeros(depth.shape + (3,), np.float32)
    face = np.isfinite(depth)
    if face.any():
        lo, hi = np.nanmin(depth), np.nanmax(depth)
        out[face] = (0.15 + 0.85 * (hi - depth[face]) / max(hi - lo, 1e-6))[:, None]
    return out


def regions_to_image(regions: np.ndarray) -> np.ndarray:
    out = np.zeros(regions.shape + (3,), np.float32)
    for label, colour in REGION_COLOURS.items():
        out[regions == label] = colour
    return out


def _label(tile: np.ndarray, text: str) -> np.ndarray:
    strip = np.full((LABEL_HEIGHT, tile.shape[1], 3), 1.0, np.float32)
    cv2.putText(strip, text, (2, LABEL_HEIGHT - 4), cv2.FONT_HERSHEY_SIMPLEX, 0.33, (0, 0, 0), 1, cv2.LINE_AA)
    return np.concatenate([strip, tile], axis=0)


def _row(tiles: list[np.ndarray], labels: list[str], zoom: int) -> np.ndarray:
    big = [cv2.resize(t, None, fx=zoom, fy=zoom, interpolation=cv2.INTER_NEAREST) for t in tiles]
    return np.concatenate([_label(t, s) for t, s in zip(big, labels, strict=True)], axis=1)


def contact_sheet(faces, identities=(0, 1, 2, 3), photos: int = 6, difficulty: float = 0.5, path=None,
                  zoom: int = 2) -> np.ndarray:  # fmt: skip
    """Render the sheet as (H, W, 3) uint8 (and write it as a PNG to ``path`` if given)."""
    rows = []
    blank = np.zeros((faces.size, faces.size, 3), np.float32)
    for n, index in enumerate(identities):
        identity = faces.identity(index)
        collection = faces.render_collection(index, photos, difficulty, 0)
        yaw = [f"yaw {p[1]:+.0f}" for p in collection.poses]
        rows.append(
            _row(
                [identity.canonical_albedo, depth_to_image(identity.canonical_depth), *collection.images],
                [f"id {index} albedo", "canonical depth", *yaw],
                zoom,
            )
        )
        second = [regions_to_image(r) for r in collection.regions] if n == 0 else []
        rows.append(
            _row(
                [blank, blank, *[depth_to_image(d) for d in collection.depth_view]],
                ["", "", *["depth" for _ in range(photos)]],
                zoom,
            )
        )
        if second:
            rows.append(_row([blank, blank, *second], ["", "", *["regions" for _ in range(photos)]], zoom))
    index = identities[0]
    for d in (0.0, 1.0):
        c = faces.render_collection(index, photos, d, 1)
        rows.append(
            _row(
                [blank, blank, *c.images],
                [f"difficulty {d:.0f}", "", *[f"y{p[1]:+.0f} p{p[0]:+.0f}" for p in c.poses]],
                zoom,
            )
        )
    sheet = np.concatenate(rows, axis=0)
    image = np.clip(np.round(sheet * 255), 0, 255).astype(np.uint8)
    if path is not None:
        Path(path).parent.mkdir(parents=True, exist_ok=True)
        cv2.imwrite(str(path), image[:, :, ::-1])
    return image
