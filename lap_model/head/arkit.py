"""ARKit's 52 blendshape names and how ICT-FaceKit's expression shapes make them.

ICT names ARKit's shapes with ``_L`` / ``_R`` (the subject's left and right), and splits
``browInnerUp`` and ``cheekPuff`` into halves: an ARKit key is the sum of its ICT halves.
``tongueOut`` has no ICT shape (the template has no tongue), so a head carries 51 shape keys.
ICT's extra ``cheekRaiser`` and ``PupilDilate`` shapes are not in its expression list and are not used.
"""

from __future__ import annotations

from functools import cache

import numpy as np

ARKIT_NAMES = (
    "eyeBlinkLeft", "eyeLookDownLeft", "eyeLookInLeft", "eyeLookOutLeft", "eyeLookUpLeft",
    "eyeSquintLeft", "eyeWideLeft", "eyeBlinkRight", "eyeLookDownRight", "eyeLookInRight",
    "eyeLookOutRight", "eyeLookUpRight", "eyeSquintRight", "eyeWideRight", "jawForward", "jawLeft",
    "jawRight", "jawOpen", "mouthClose", "mouthFunnel", "mouthPucker", "mouthLeft", "mouthRight",
    "mouthSmileLeft", "mouthSmileRight", "mouthFrownLeft", "mouthFrownRight", "mouthDimpleLeft",
    "mouthDimpleRight", "mouthStretchLeft", "mouthStretchRight", "mouthRollLower", "mouthRollUpper",
    "mouthShrugLower", "mouthShrugUpper", "mouthPressLeft", "mouthPressRight", "mouthLowerDownLeft",
    "mouthLowerDownRight", "mouthUpperUpLeft", "mouthUpperUpRight", "browDownLeft", "browDownRight",
    "browInnerUp", "browOuterUpLeft", "browOuterUpRight", "cheekPuff", "cheekSquintLeft",
    "cheekSquintRight", "noseSneerLeft", "noseSneerRight", "tongueOut",
)  # fmt: skip
MISSING = ("tongueOut",)
SPLIT = {"browInnerUp": ("browInnerUp_L", "browInnerUp_R"), "cheekPuff": ("cheekPuff_L", "cheekPuff_R")}


# ARKit names that end in Left / Right but name a direction, not a side: ICT keeps them whole
WHOLE = ("jawLeft", "jawRight", "mouthLeft", "mouthRight")


def ict_names(arkit: str) -> tuple[str, ...]:
    """The ICT shapes whose sum is this ARKit shape ('eyeBlinkLeft' -> ('eyeBlink_L',))."""
    if arkit in SPLIT:
        return SPLIT[arkit]
    for side, suffix in (("Left", "_L"), ("Right", "_R")):
        if arkit.endswith(side) and arkit not in WHOLE:
            return (arkit[: -len(side)] + suffix,)
    return (arkit,)


@cache
def shape_key_names() -> tuple[str, ...]:
    """The ARKit names a head carries, in ARKit's order (all but :data:`MISSING`)."""
    return tuple(n for n in ARKIT_NAMES if n not in MISSING)


def arkit_deltas(expression: np.ndarray, names: tuple[str, ...]) -> np.ndarray:
    """(K, V, 3) ICT expression deltas (ICT ``names``) -> (51, V, 3) deltas of the ARKit shape keys."""
    index = {n: i for i, n in enumerate(names)}
    out = np.empty((len(shape_key_names()),) + expression.shape[1:], expression.dtype)
    for k, arkit in enumerate(shape_key_names()):
        out[k] = sum(expression[index[n]] for n in ict_names(arkit))
    return out
