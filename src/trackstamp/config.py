"""One nested configuration tree: a small pydantic model per stage (KISS-ICP style).

Factories unpack a stage's model into the keyword arguments of its constructor, so the
algorithms never see pydantic. Every run writes the resolved tree (``config.yaml``).
Each stage's section is owned by that stage; add fields there, with units in their names.
"""

from __future__ import annotations

from pathlib import Path

import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError

from trackstamp.errors import InputError


class _Section(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class TopicsConfig(_Section):
    """Contract 1 topic names."""

    scan: str = "/scan"
    pose: str = "/odom"
    tf: str = "/tf"
    tf_static: str = "/tf_static"
    image: str = "/camera/image/compressed"
    image_raw: str = "/camera/image"
    camera_info: str = "/camera/camera_info"
    odom_frame: str = "odom"
    base_frame: str = "base_link"
    camera_frame: str = "camera_optical"


class ReaderConfig(_Section):
    topics: TopicsConfig = TopicsConfig()
    decode_images: bool = True
    pose_max_gap_s: float = Field(0.5, gt=0, description="largest pose gap bridged by interpolation")


class SimConfig(_Section):
    """Simulator defaults; the scenario presets override some of them."""

    scenario: str = "campus"
    duration_s: float = Field(600.0, gt=0)
    seed: int = 0
    laser_mode: str = Field("0.5deg", pattern="^(0.5deg|1deg)$")
    camera: bool = True
    camera_width_px: int = 1280
    camera_height_px: int = 1024
    camera_rate_hz: float = 5.0
    jpeg_quality: int = Field(85, ge=10, le=100)


class MotionConfig(_Section):
    """Motion detection (Katz et al. 2008): free-space evidence from previous scans."""

    n_previous_scans: int = Field(3, ge=1)
    p_hit: float = 0.7
    p_free: float = 0.35
    range_sigma_m: float = 0.05
    free_margin_m: float = 0.3
    dynamic_threshold: float = 0.6


class SegmentationConfig(_Section):
    distance_threshold_m: float = Field(0.3, gt=0)
    min_points: int = Field(1, ge=1)


class EgomotionConfig(_Section):
    n_reference_scans: int = Field(5, ge=1)
    max_iterations: int = 30
    max_correspondence_m: float = 0.5


class TrackerConfig(_Section):
    """Sample-based JPDA (Frank et al. 2003)."""

    n_particles: int = Field(200, ge=10)
    gate_m: float = Field(1.5, gt=0)
    p_detection: float = Field(0.9, gt=0, le=1)
    clutter_density_per_m2: float = Field(0.01, gt=0)
    measurement_sigma_m: float = 0.2
    accel_sigma_mps2: float = 2.0
    turn_rate_sigma_radps: float = 0.5
    max_missed_s: float = 1.0
    init_p_dynamic: float = 0.6
    random_state: int = 0


class PersistencyConfig(_Section):
    """2-state HMM of eq. (1); A comes from the design profile."""

    c1: float = 0.8
    c2: float = 0.6
    prior_persistent: float = 0.5
    threshold: float = 0.5
    min_scans: int = Field(10, ge=1)


class StampConfig(_Section):
    res0_m: float = Field(0.15, gt=0)
    n_levels: int = Field(3, ge=1)
    size_cells: int = Field(80, ge=4)
    threshold: float = Field(0.5, gt=0, lt=1)
    p_occupied: float = 0.7
    p_free: float = 0.4
    icp_max_iterations: int = 50
    icp_max_correspondence_m: float = 0.5


class ClusteringConfig(_Section):
    method: str = Field("em", pattern="^(em|hierarchical|spectral|vbgmm)$")
    n_classes: int = 3
    n_init: int = 10
    spectral_k: int = 5
    random_state: int = 0


class ClassifierConfig(_Section):
    logitboost_iterations: int = 40
    svm_c: float = 1.0
    svm_gamma: float = 1.0
    random_state: int = 0


class SamplesConfig(_Section):
    object_height_prior_m: float = 1.8
    roi_min_px: int = 16
    roi_size_px: int = 64


class OnlineConfig(_Section):
    enabled: bool = False
    every_n_tracks: int = 20
    every_s: float = 60.0


class EvaluationConfig(_Section):
    match_threshold_m: float = 1.0
    max_range_m: float = 30.0
    fov_deg: float | None = None
    n_folds: int = 5
    random_state: int = 0


class TrackstampConfig(_Section):
    """The whole tree."""

    reader: ReaderConfig = ReaderConfig()
    sim: SimConfig = SimConfig()
    motion: MotionConfig = MotionConfig()
    segmentation: SegmentationConfig = SegmentationConfig()
    egomotion: EgomotionConfig = EgomotionConfig()
    tracker: TrackerConfig = TrackerConfig()
    persistency: PersistencyConfig = PersistencyConfig()
    stamp: StampConfig = StampConfig()
    clustering: ClusteringConfig = ClusteringConfig()
    classifier: ClassifierConfig = ClassifierConfig()
    samples: SamplesConfig = SamplesConfig()
    online: OnlineConfig = OnlineConfig()
    evaluation: EvaluationConfig = EvaluationConfig()

    def to_yaml(self) -> str:
        return yaml.safe_dump(self.model_dump(mode="json"), sort_keys=False)

    def updated(self, overrides: dict) -> TrackstampConfig:
        """A copy with nested ``overrides`` applied and validated."""
        merged = _deep_merge(self.model_dump(mode="json"), overrides)
        return TrackstampConfig.model_validate(merged)


def _deep_merge(base: dict, over: dict) -> dict:
    out = dict(base)
    for k, v in over.items():
        if isinstance(v, dict) and isinstance(out.get(k), dict):
            out[k] = _deep_merge(out[k], v)
        else:
            out[k] = v
    return out


def load_config(path: Path | str | None) -> TrackstampConfig:
    """The default tree, updated from a YAML file if given. Bad files raise InputError."""
    if path is None:
        return TrackstampConfig()
    p = Path(path)
    if not p.is_file():
        raise InputError(f"{p}: config file not found")
    try:
        data = yaml.safe_load(p.read_text()) or {}
    except yaml.YAMLError as e:
        raise InputError(f"{p}: not valid YAML ({str(e).splitlines()[0]})") from None
    if not isinstance(data, dict):
        raise InputError(f"{p}: config must be a mapping of sections")
    try:
        return TrackstampConfig().updated(data)
    except ValidationError as e:
        err = e.errors()[0]
        where = ".".join(str(x) for x in err["loc"])
        raise InputError(f"{p}: {where}: {err['msg']}") from None
