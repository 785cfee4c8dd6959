"""Every default of LAP Face lives here, in frozen dataclasses.

A config file (JSON) only overrides these values; an unknown key is an error
(see :func:`from_dict`).  Nothing else in the package hard-codes a constant that
belongs to the method.
"""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass, field, fields, is_dataclass
from pathlib import Path
from typing import Any

from .errors import ConfigError

SUPPORTED_TARGET_SIZES = (64, 128, 256)


@dataclass(frozen=True)
class RendererConfig:
    """Camera and scene constants of Unsup3D (Wu et al. 2020), which LAP keeps."""

    fov_deg: float = 10.0  # full field of view of the pinhole camera
    min_depth: float = 0.9
    max_depth: float = 1.1
    border_depth: float = 1.05  # depth forced on a 2-pixel left/right border of the canonical map
    rot_center_depth: float = 1.0  # rotations are about the point (0, 0, rot_center_depth)
    xyz_rotation_range_deg: float = 60.0  # tanh output * this = Euler angles (x pitch, y yaw, z roll)
    xy_translation_range: float = 0.1
    z_translation_range: float = 0.0
    # Lighting: ambient and diffuse in [0, 1], direction (lx, ly, 1) normalised.
    light_xy_range: float = 1.0

    def in_view_units(self) -> RendererConfig:
        """This camera with every view range set to 1, so that a raw view is a
        :class:`~lap_model.results.View` as such: (pitch, yaw, roll) in degrees, then the translation in
        model units."""
        return dataclasses.replace(self, xyz_rotation_range_deg=1.0, xy_translation_range=1.0,
                                   z_translation_range=1.0)  # fmt: skip


@dataclass(frozen=True)
class NetworkConfig:
    """Widths and variants of the networks (paper sections 3 and 4)."""

    nf: int = 16  # base width; the official LAP code uses 64
    zdim: int = 128  # latent size of the view/light encoders; official 512
    agg_channels: int = 128  # c, the channels of the aggregated ID code x_i
    image_size: int = 64  # photos are resized to this for the aggregation, view, light and confidence nets
    canonical_size: int = 64  # size of the ID-consistent a_c, d_c
    target_sizes: tuple[int, ...] = (64, 128, 256)  # one attribute-refining network per output size
    aggregation: str = "adaptive"  # "adaptive" (eq. 4, softmax weights) | "average" (ablation)
    injection: str = "last3"  # "last3" (8x8, 4x4, 1x1; paper) | "full" | "vector" | "none"
    filtered_connection: bool = True
    refiner_max_mult: int = 4  # the refiners' widest layer is nf * this (keeps the shipped file small)
    refine_residual_scale: float = 0.5  # refiner predicts a tanh residual on the canonical raw maps

    def __post_init__(self):
        if self.aggregation not in ("adaptive", "average"):
            raise ConfigError(
                f"network.aggregation must be 'adaptive' or 'average', not {self.aggregation!r}"
            )
        if self.injection not in ("last3", "full", "vector", "none"):
            raise ConfigError(
                f"network.injection must be one of 'last3', 'full', 'vector', 'none', not {self.injection!r}"
            )
        for s in self.target_sizes:
            if s not in SUPPORTED_TARGET_SIZES:
                raise ConfigError(f"target size {s} is not supported; choose from {SUPPORTED_TARGET_SIZES}")
        if self.image_size != 64 or self.canonical_size != 64:
            raise ConfigError("image_size and canonical_size are fixed at 64 in this release")
        if self.nf < 4 or self.zdim < 8 or self.agg_channels < 8:
            raise ConfigError("network widths are too small (nf >= 4, zdim >= 8, agg_channels >= 8)")


@dataclass(frozen=True)
class LossConfig:
    """Loss weights (paper eqs. 3 and 5, Unsup3D's perceptual term)."""

    flip_weight: float = 0.5  # weight of the flipped branch (eq. 2 -> eq. 3 with sigma')
    perceptual_weight: float = 1.0  # the structural term (losses.structural_term: SSIM, no weights)
    relaxed_region_weight: float = 0.3  # M_re on eyes, brows and mouth (eq. 5)
    use_relaxed: bool = True
    # Documented deviation (see docs/training.md): on synthetic collections the ground-truth depth
    # may guide the start of the curriculum; the weight fades to `depth_supervision_end`.
    depth_supervision_start: float = 0.0
    depth_supervision_end: float = 0.0
    # The same deviation, in the target photo's view (what SIDE and MAD score): scale-invariant L1
    # of the depth plus (1 - cos) of the normals, against the photo's ground truth.
    view_depth_supervision: float = 0.0
    view_normal_supervision: float = 0.0
    # The same deviation for the viewpoint: each photo's view against its true pose
    # (losses.view_supervision: angle errors in tens of degrees plus shifts in 1 % of the frame).
    view_supervision: float = 0.0
    eps: float = 1e-7


@dataclass(frozen=True)
class SyntheticConfig:
    image_size: int = 64
    num_identities: int = 100000  # identity indices are seeds; held-out sets use a disjoint range
    heldout_offset: int = 10_000_000
    supersample: int = 1  # anti-aliasing: n x n samples per pixel (1: a cheaper outline blend; docs/data.md)
    generator: str = "canonical"  # "canonical" (MediaPipe's mesh deformed), "ict" (ICT-FaceKit) or "mixed"
    ict_fraction: float = 0.5  # with "mixed": the share of identities drawn from the ICT generator


@dataclass(frozen=True)
class StageConfig:
    name: str = "aggregate"  # "aggregate" | "personalize" | "joint"
    steps: int = 1000
    lr: float = 1e-4
    difficulty_start: float = 0.0  # curriculum: linear from start to end over the stage
    difficulty_end: float = 1.0
    target_size: int = 64


@dataclass(frozen=True)
class TrainConfig:
    batch_identities: int = 8
    min_set: int = 1
    max_set: int = 6
    seed: int = 0
    threads: int = 0  # 0 = torch default
    log_every: int = 20
    sample_every: int = 500
    checkpoint_every: int = 200
    curriculum: bool = True
    single_image: bool = False  # Unsup3D-re: no aggregation across photos, no personalisation
    pool_new_per_step: int = 1  # synthetic identities rendered per step into the growing pool
    pool_initial: int = 24
    stages: tuple[StageConfig, ...] = (
        StageConfig("aggregate", 3000, 1e-4, 0.0, 1.0, 64),
        StageConfig("personalize", 1000, 1e-4, 0.5, 1.0, 64),
        StageConfig("joint", 500, 1e-4, 1.0, 1.0, 64),
    )


@dataclass(frozen=True)
class PriorConfig:
    """The MediaPipe landmark prior under LAP (issue 9; docs/model.md).

    With ``ModelConfig.prior = "landmarks"`` the canonical depth is the photos' aggregated landmark
    depth plus a learned residual (zero at initialisation), the aggregation nets see each photo
    with its own prior depth, and (``view`` true) the viewpoint is the landmark pose plus a learned
    residual.
    """

    depth_residual: float = 0.05  # tanh residual range on the prior depth, model units
    view: bool = True  # the view net refines the landmark pose (False: it predicts the view alone)
    view_residual: float = 0.25  # of the raw (tanh) view range: 0.25 x 60 deg = +-15 deg
    # A pixel-aligned residual: each photo unwrapped into the canonical frame through its own prior
    # depth and (detached) predicted view, aggregated per pixel, decoded by a small U-Net
    # (networks.PixelAlignedResidual); it adds to the depth decoder's raw residual.
    pixel_residual: bool = True  # the shipped model's since 0.3 (docs/model.md); False: 0.2's architecture


@dataclass(frozen=True)
class ModelConfig:
    renderer: RendererConfig = field(default_factory=RendererConfig)
    network: NetworkConfig = field(default_factory=NetworkConfig)
    loss: LossConfig = field(default_factory=LossConfig)
    prior: str = "landmarks"  # "landmarks" (MediaPipe shape prior) | "none" (paper-pure LAP)
    landmark_prior: PriorConfig = field(default_factory=PriorConfig)

    def __post_init__(self):
        if self.prior not in ("landmarks", "none"):
            raise ConfigError(f"model.prior must be 'landmarks' or 'none', not {self.prior!r}")


@dataclass(frozen=True)
class CollectionFitConfig:
    """The test-time fit of the personalised face to every photo of the collection
    (:mod:`lap_model.inference.collection_fit`; not part of a model, so not stamped in its weights)."""

    min_photos: int = 3  # with fewer the shared albedo absorbs what the shape should explain
    # Adam steps at the canonical size.  At one rate for all (0.05) 150 were needed: 75 cost 3.5 % of
    # the six-photo SIDE, a coarse start at 32 px 3.6-5.6 %; with the views and lights at twice the
    # rate (pose_lr), 75 cost 2.0 % and 90 0.3 % (research/README.md, "Faster collection fits")
    steps: int = 85
    # The shared depth residual's grid side (bicubic up to the canonical size), the weight of its
    # bending (mean squared Laplacian) and Adam's rate on the albedo, the residual and the tints (in
    # FIT_STEPS' units).  32 / 0.03 / 0.08 against 0.13.0's 16 / 0.01 / 0.05: six-photo SIDE / MAD
    # -4.4 % / -4.6 % on the canonical-mesh tuning set and -0.2 % / -4.4 % on the ICT tuning set, sets
    # apart from every test identity (research/README.md, "A finer residual grid")
    coarse: int = 32
    smooth: float = 0.03
    lr: float = 0.08
    # Adam on each photo's view and light: a view starts degrees away and moves at most one rate a step
    pose_lr: float = 0.1
    # Each pixel's error is Cauchy-weighted at this many times its photo's median error (0: a plain
    # absolute error).  4 was chosen on held-out collections 10-19 (3, 4, 6, 8: docs/texture.md).
    robust: float = 4.0
    # Steps between redraws of the z-buffer (which triangle each photo pixel sees); the depth is still
    # interpolated anew each step.  5 cost 0.7-0.8 % of the six-photo SIDE on 12 identities of each
    # held-out set, 10 cost 1.8-3.4 % (research/README.md, "Faster collection fits").
    zbuffer_every: int = 5
    # The face is near mirror-symmetric in the canonical frame (Unsup3D's premise; the networks' flip
    # losses): the residual grid's squared asymmetry and the albedo's mean absolute asymmetry cost this
    # much, so that what one side shows also shapes the other and the free albedo cannot take up the
    # shading that the shape should explain.  0.1 / 0.1: six-photo SIDE / MAD -4.0 % / -6.4 % on all 120
    # targets of the ICT tuning set, -8.4 % / -8.2 % on the canonical-mesh one (photo 0 the target;
    # research/README.md, "A symmetric fit")
    symmetry_depth: float = 0.1
    symmetry_albedo: float = 0.1

    def __post_init__(self):
        invalid = self.steps < 0 or self.zbuffer_every < 1 or self.coarse < 3 or self.smooth < 0
        invalid = invalid or self.symmetry_depth < 0 or self.symmetry_albedo < 0
        invalid = invalid or self.lr <= 0 or self.pose_lr <= 0 or self.robust < 0
        if self.min_photos < 2 or invalid:
            raise ConfigError(f"collection fit: invalid settings {self}")


@dataclass(frozen=True)
class ReconstructOptions:
    """What one reconstruction is asked for: the one home of the defaults of ``reconstruct`` /
    ``reconstruct_all``, the add-on's ``Request``, ``lap-reconstruct`` and the Blender batch (their
    shared flags: :mod:`lap_model.flags`).  Checked where they are used (``reconstruct_all``)."""

    resolution: int = 128  # R, the side of the output maps (SUPPORTED_TARGET_SIZES)
    detect: bool = True  # find and crop the face (False: the photos are already face crops)
    refine_steps: int = 0  # per-subject fine-tuning steps before the reconstruction (0: none)
    refine_lr: float = 1e-4  # the training learning rate: larger steps wreck the prior in a few steps
    collection_fit: bool | CollectionFitConfig = True  # fit the face to every photo (from 3 photos on)
    texture: str = "photos"  # the albedo from the photos, or "model": the network's own
    texture_size: int = 512  # the texture's side T in pixels, 16 to 2048
    texture_exclude: tuple[int, ...] = ()  # photos left out of the texture (the held-out check)
    texture_denoise: float | None = None  # how hard each photo's grain is filtered (None: the default)
    device: str = "cpu"  # where the shipped model loads when no model is given


@dataclass(frozen=True)
class Config:
    model: ModelConfig = field(default_factory=ModelConfig)
    train: TrainConfig = field(default_factory=TrainConfig)
    synthetic: SyntheticConfig = field(default_factory=SyntheticConfig)


def _build(cls, data: Any, where: str):
    if not is_dataclass(cls):
        return data
    if isinstance(data, cls):
        return data
    if not isinstance(data, dict):
        raise ConfigError(f"{where or 'config'} must be a mapping, got {type(data).__name__}")
    known = {f.name: f for f in fields(cls)}
    unknown = sorted(set(data) - set(known))
    if unknown:
        raise ConfigError(f"unknown config key(s) {unknown} in {where or 'config'}; known: {sorted(known)}")
    kwargs = {}
    defaults = cls()
    for name, value in data.items():
        _ = known[name]  # validated above
        default = getattr(defaults, name)
        sub = f"{where}.{name}" if where else name
        if is_dataclass(default):
            kwargs[name] = _build(type(default), value, sub)
        elif name == "stages":
            kwargs[name] = tuple(_build(StageConfig, v, f"{sub}[{i}]") for i, v in enumerate(value))
        elif isinstance(default, tuple):
            kwargs[name] = tuple(value)
        else:
            kwargs[name] = value
    try:
        return dataclasses.replace(defaults, **kwargs)
    except TypeError as exc:  # pragma: no cover - defensive
        raise ConfigError(f"bad value in {where or 'config'}: {exc}") from exc


def from_dict(data: dict, cls=Config):
    """Build ``cls`` from nested overrides; unknown keys raise :class:`ConfigError`."""
    return _build(cls, data, "")


# Options this version no longer has, by section of a stored model config, with the value that meant
# "off".  Weights files written before they went still carry them at that value; one switched on
# needs a network or loss this version does not build (the last commit with them: a58ad5d).
RETIRED_OPTIONS = {
    "landmark_prior": {"target_guide": False},
    "loss": {
        "perceptual": "structural",
        "vgg16_path": "",
        "set_view_depth_supervision": 0.0,
        "set_view_normal_supervision": 0.0,
    },
}


def drop_retired_options(stored: dict) -> dict:
    """A copy of a stored model config without the :data:`RETIRED_OPTIONS` it holds at their "off"
    value; :class:`ConfigError` naming the option for one switched on."""
    data = json.loads(json.dumps(stored))
    for section, retired in RETIRED_OPTIONS.items():
        values = data.get(section)
        if not isinstance(values, dict):  # absent, or malformed: from_dict names the problem
            continue
        for key, off in retired.items():
            value = values.pop(key, off)
            if value != off:
                raise ConfigError(
                    f"stored config sets {section}.{key} = {value!r}, an option this version no longer "
                    f"has (only {off!r} loads); load it with lap_model at commit a58ad5d"
                )
    return data


def model_config_from_stored(stored: dict) -> ModelConfig:
    """The :class:`ModelConfig` a weights file was written with.  Keys it predates take the values its
    architecture had: no ``prior`` means paper-pure LAP (v0.1.0), and a landmark prior without
    ``pixel_residual`` had no pixel-aligned residual.  Retired options are dropped where they are off
    (:func:`drop_retired_options`)."""
    data = drop_retired_options(stored)
    data.setdefault("prior", "none")
    if data["prior"] == "landmarks":
        data.setdefault("landmark_prior", {}).setdefault("pixel_residual", False)
    return from_dict(data, ModelConfig)


def to_dict(cfg) -> dict:
    return json.loads(json.dumps(dataclasses.asdict(cfg)))


def load_config(path: str | Path) -> Config:
    path = Path(path)
    try:
        data = json.loads(path.read_text())
    except FileNotFoundError as exc:
        raise ConfigError(f"{path}: config file not found") from exc
    except json.JSONDecodeError as exc:
        raise ConfigError(f"{path}: not valid JSON ({exc})") from exc
    return from_dict(data)
