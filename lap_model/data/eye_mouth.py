"""The eye and mouth textures of a synthetic identity (:mod:`texture` draws the skin atlas).

Eye: u across the eye opening, v from the upper to the lower lid.  Mouth: v = 0 at the upper lip,
1 at the lower.
"""

from __future__ import annotations

import numpy as np

from .appearance import Appearance
from .noise import smoothstep, value_noise


def eye_texture(app: Appearance, rng: np.random.Generator, size: int):
    """(albedo (size, size, 3), gloss (size, size)) of an eye: sclera, iris of ``app.iris``, pupil."""
    vs, us = (np.mgrid[0:size, 0:size].astype(np.float32) + 0.5) / size
    sclera = np.array([0.78, 0.74, 0.70]) * rng.uniform(0.8, 1.0)
    # Pink toward the corners, shadowed by the upper lid and the lashes.
    corner = np.minimum(us, 1 - us)
    tex = sclera * (1 - 0.2 * smoothstep((0.25 - corner) / 0.25))[..., None] * np.array([1.0, 0.9, 0.88])
    # The iris is round on the eyeball: in this texture (eye ~2.6 cm wide, ~0.7 cm tall) an ellipse.
    du, dv = (us - 0.5) / 0.24, (vs - 0.45) / 0.9
    r = np.sqrt(du**2 + dv**2)
    iris_noise = 1 + 0.25 * value_noise(rng, size, 8)
    iris = app.iris * iris_noise[..., None] * (1 - 0.45 * smoothstep((r - 0.75) / 0.25))[..., None]
    tex = np.where((r < 1.0)[..., None], iris, tex)
    tex = np.where((r < 0.42)[..., None], np.array([0.03, 0.03, 0.03]), tex)
    tex *= (0.35 + 0.65 * smoothstep(vs / 0.5))[..., None]
    gloss = np.full((size, size), 1.0, np.float32)
    return tex.astype(np.float32), gloss


def mouth_texture(app: Appearance, rng: np.random.Generator, size: int):
    """(albedo, gloss) of the mouth seen when the jaw opens: cavity, upper teeth, tongue."""
    vs, us = (np.mgrid[0:size, 0:size].astype(np.float32) + 0.5) / size
    cavity = np.array([0.16, 0.05, 0.05])
    tex = np.broadcast_to(cavity, (size, size, 3)).copy()
    teeth = np.array([0.86, 0.83, 0.74]) * rng.uniform(0.8, 1.0)
    gaps = 1 - 0.25 * (np.abs(np.sin(us * np.pi * 10)) < 0.12)
    upper_teeth = (vs < 0.2) & (np.abs(us - 0.5) < 0.38)
    tex[upper_teeth] = (teeth * gaps[..., None])[upper_teeth]
    tongue = ((us - 0.5) / 0.3) ** 2 + ((vs - 0.8) / 0.2) ** 2 < 1
    tex[tongue] = app.lip * 0.7
    tex *= (0.6 + 0.4 * smoothstep(np.abs(vs - 0.5) / 0.5))[..., None]  # darker deep inside
    gloss = np.full((size, size), 0.3, np.float32)
    return tex.astype(np.float32), gloss
