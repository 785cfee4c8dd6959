"""The Python API of the add-on: photos -> a reconstruction -> a new collection in a scene.

Two halves, so that the model can run on a worker thread while only the main thread touches Blender:

* :func:`compute` (no bpy data touched): loads the model (cached), calls
  ``lap_model.reconstruct.reconstruct`` (which times its stages) and :func:`assemble` (the mesh);
* :func:`build` (main thread): hands the arrays to :mod:`.scene`.

:func:`reconstruct_photos` does both in one call; the ``lap.reconstruct`` operator does the same two
steps through :mod:`.jobs`.  ``lap_model``'s model side is imported lazily (its config, plain dataclasses,
is not), so that enabling the add-on does not load PyTorch.
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass, field, fields, replace

import numpy as np

from lap_model.config import ReconstructOptions  # plain dataclasses: no PyTorch

from . import geometry

DEFAULT_NAME = "LAP Face"


@dataclass(frozen=True)
class Request:
    """Everything one reconstruction needs, as plain values (safe to hand to a worker thread):
    lap_model's :class:`~lap_model.config.ReconstructOptions` and what the add-on does with the result."""

    photos: tuple[str, ...]
    target: int = 0
    # what the model is asked for (resolution, detect, refinement, collection fit, texture, device)
    options: ReconstructOptions = ReconstructOptions()
    step: int = 1  # mesh density: every step-th depth row/column
    depth_scale: float = 1.0
    weights_path: str | None = None  # None: lap_model's default (shipped) weights
    normal_map: bool = False
    set_camera: bool = True
    set_world: bool = True
    name: str = DEFAULT_NAME
    asset: str = "face"  # "face" (the relief) | "head" (the full head, lap_model.head) | "both"
    head_expression: str = "PHOTO"  # the head's shape keys at the photo's expression, or "NEUTRAL"
    head_texture_size: int = 1024  # the head's skin atlas height (its width is twice that)
    head_detail: str = "full"  # the head's level of detail: "full" or "low" (lap_model.head.lod)


ASSETS = ("face", "head", "both")


def request_of(photos, **settings) -> Request:
    """A :class:`Request` for ``photos`` from keyword settings: the fields of ``ReconstructOptions``
    go into its ``options``, the others are the request's own."""
    option_names = {f.name for f in fields(ReconstructOptions)}
    options = {k: v for k, v in settings.items() if k in option_names}
    rest = {k: v for k, v in settings.items() if k not in option_names}
    base = rest.pop("options", ReconstructOptions())
    return Request(photos=tuple(str(p) for p in photos), options=replace(base, **options), **rest)


@dataclass
class Computed:
    """What :func:`compute` hands to :func:`build`."""

    request: Request
    reconstruction: object  # lap_model.results.Reconstruction
    mesh: object  # lap_model.results.MeshArrays
    mask: np.ndarray  # (R, R) bool, canonical pixels kept in the mesh
    scale: float  # mesh units per model unit
    timings: dict[str, float] = field(default_factory=dict)
    head: object = None  # lap_model.head.build.HeadArrays when the request's asset has a head


_model_lock = threading.Lock()
_models: dict[tuple[str, str], object] = {}


def get_model(weights_path: str | None, device: str):
    """The model for these weights on this device, loaded once per Blender session."""
    from lap_model.reconstruct import load_model

    key = (weights_path or "", device)
    with _model_lock:
        model = _models.get(key)
        if model is None:
            model = load_model(weights_path, device=device)
            _models[key] = model
        return model


def clear_model_cache() -> None:
    with _model_lock:
        _models.clear()


def _scaled(progress, lo: float, hi: float):
    """A progress callback mapping [0, 1] onto [lo, hi] of ``progress``."""
    if progress is None:
        return None
    return lambda fraction, message: progress(lo + (hi - lo) * float(fraction), str(message))


def compute(
    request: Request, progress=None, cancel: threading.Event | None = None, timings: dict | None = None
) -> Computed:
    """Run the model and make the mesh arrays.  Touches no Blender data (worker-thread safe).

    ``progress(fraction, message)`` is called from this thread; ``cancel`` is a threading.Event.
    Raises lap_model.errors.LapError subclasses (PhotoError, NoFaceError, WeightsError, CancelledError,
    ConfigError).  ``timings`` (filled as the stages run, so it survives an error) gets seconds per
    stage: load model, load photos, detect, model (lap_model.reconstruct's), mesh.
    """
    from lap_model.reconstruct import reconstruct

    timings = timings if timings is not None else {}
    timings.update(dict.fromkeys(("load model", "load photos", "detect"), 0.0))
    _step(progress, cancel, 0.0, "Loading the model")
    started = time.perf_counter()
    model = get_model(request.weights_path, request.options.device)  # cached here, so timed here
    timings["load model"] = time.perf_counter() - started
    rec = reconstruct(list(request.photos), request.target, request.options, model=model,
                      progress=_scaled(progress, 0.05, 0.9), cancel=cancel, timings=timings)  # fmt: skip
    _step(progress, cancel, 0.92, "Building the mesh")
    computed = assemble(rec, request, timings)
    _step(progress, cancel, 0.97, "Building the scene")
    return computed


def _step(progress, cancel: threading.Event | None, fraction: float, message: str) -> None:
    from lap_model.errors import CancelledError

    if cancel is not None and cancel.is_set():
        raise CancelledError("reconstruction cancelled")
    if progress is not None:
        progress(fraction, message)


def assemble(rec, request: Request, timings: dict | None = None) -> Computed:
    """A reconstruction (``lap_model.results.Reconstruction``) -> the mesh arrays :func:`build` needs,
    at the request's density and relief scale; ``timings`` gets the "mesh" seconds."""
    from lap_model.mesh import depth_to_mesh, face_mesh

    timings = timings if timings is not None else {}
    started = time.perf_counter()
    mask = face_mask(rec)
    depth = geometry.scale_relief(rec.depth, mask, request.depth_scale)
    if rec.face_mask is not None:  # the artist-ready mesh: oval rim, smooth surface (lap_model.mesh)
        mesh = face_mesh(depth, rec.fov_deg, rec.face_mask, density=max(4, rec.resolution // request.step))
    else:  # a reconstruction without the face prior (hand-made ones): the plain grid mesh
        mesh = depth_to_mesh(depth, rec.fov_deg, mask=mask, step=request.step)
    timings["mesh"] = time.perf_counter() - started
    head = assemble_head(rec, request, float(mesh.scale), timings)
    return Computed(request, rec, mesh, mask, float(mesh.scale), timings, head)


def assemble_head(rec, request: Request, scale: float, timings: dict):
    """The full head in the face relief's frame when the request asks for one (None otherwise)."""
    if request.asset not in ASSETS:
        from lap_model.errors import ConfigError

        raise ConfigError(f"unknown asset {request.asset!r}; choose one of {', '.join(ASSETS)}")
    if request.asset == "face":
        return None
    from lap_model.head.build import build_head
    from lap_model.head.lod import at_detail

    head = build_head(rec, scale, texture_size=request.head_texture_size)
    timings.update(head.timings)
    return at_detail(head, request.head_detail)


def face_mask(rec) -> np.ndarray:
    """Canonical pixels of the face: those the predicted view sends into the target's face region."""
    v = rec.view
    visible = geometry.canonical_mask(
        rec.depth, rec.mask_view, v.rotation_deg, v.translation, rec.rot_center_depth, rec.fov_deg
    )
    # the model's face prior cuts the hair and background margin away (see lap_model.results)
    return visible if rec.face_mask is None else visible & rec.face_mask


def build(computed: Computed, scene=None):
    """Turn ``computed`` into a new collection of ``scene`` (main thread only).  Returns the collection."""
    import bpy

    from . import scene as scene_mod

    scene = scene or bpy.context.scene
    t = time.perf_counter()
    collection = scene_mod.build_reconstruction(scene, computed)
    computed.timings["scene build"] = time.perf_counter() - t
    return collection


def reconstruct_photos(photos, scene=None, progress=None, cancel=None, **settings):
    """Photos (paths) -> a new collection in ``scene`` holding the face mesh, its material, sun, world
    and camera.  ``settings`` are :class:`Request` fields (target, step, depth_scale, weights_path,
    normal_map, set_camera, set_world, name, ...) and :class:`~lap_model.config.ReconstructOptions`
    fields (resolution, detect, refine_steps, device, ...), which go into the request's ``options``.

    Returns ``(collection, computed)``; raises lap_model.errors.LapError subclasses on bad input."""
    request = request_of(photos, **settings)
    computed = compute(request, progress=progress, cancel=cancel)
    return build(computed, scene), computed
