"""The photo collections LAP learns from (no bpy, no torch needed except for ``sample_batch``).

* :class:`SyntheticFaces`: deterministic synthetic identities with exact ground truth
  (:mod:`.synthetic`), batched by :meth:`SyntheticFaces.sample_batch` or a :class:`SyntheticPool`.
* :func:`read_evalset` / :func:`write_synthetic_evalset`: the evaluation format (:mod:`.evalset`).
* :class:`RealCollections`: one folder per identity of real photos (:mod:`.collections`).
* :func:`contact_sheet`: a picture of what the generator makes (:mod:`.sheet`).

See docs/data.md.
"""

from .collections import LoadReport, RealCollection, RealCollections
from .evalset import EvalPhoto, read_evalset, write_synthetic_evalset
from .pool import SyntheticPool
from .sheet import contact_sheet
from .synthetic import Collection, Identity, Photo, SyntheticFaces

__all__ = [
    "Collection",
    "EvalPhoto",
    "Identity",
    "LoadReport",
    "Photo",
    "RealCollection",
    "RealCollections",
    "SyntheticFaces",
    "SyntheticPool",
    "contact_sheet",
    "read_evalset",
    "write_synthetic_evalset",
]
