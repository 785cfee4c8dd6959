"""One synthetic identity's appearance: its colours and style choices (:mod:`texture` draws them,
:mod:`texture` and :mod:`eye_mouth` paint with them)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Appearance:
    """The colours and style choices of one identity (reported in contact sheets and docs)."""

    skin: np.ndarray  # (3,)
    hair: np.ndarray
    brow: np.ndarray
    iris: np.ndarray
    lip: np.ndarray
    hairline_y: float  # template cm; lower = more hair on the forehead
    bald: bool
    long_hair: bool
    beard: float  # 0 none .. 1 full beard
    freckles: bool
    hair_volume: float  # cm the hair stands off the scalp
