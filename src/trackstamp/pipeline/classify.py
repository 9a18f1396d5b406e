"""The supervised stage (paper §5): laser SVM and vision LogitBoost trained on the automatic
labels, fused by Bayesian averaging (eq. 10), saved and loaded without pickle."""

from __future__ import annotations

import json
import logging
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from trackstamp.config import ClassifierConfig
from trackstamp.errors import InputError
from trackstamp.learning.classifiers import classifier_from_config, load_model, save_model
from trackstamp.learning.fusion import bayesian_average
from trackstamp.records import LABELS

log = logging.getLogger(__name__)

MIN_PER_CLASS = 5
"""A class with fewer training samples is left out of a model (its probability is then 0)."""


def expand_proba(est, X: np.ndarray) -> np.ndarray:
    """``est.predict_proba`` with one column per class of ``LABELS`` (absent classes: 0)."""
    p = np.zeros((X.shape[0], len(LABELS)))
    if X.shape[0] == 0:
        return p
    raw = est.predict_proba(X)
    for j, c in enumerate(est.classes_):
        p[:, LABELS.index(str(c))] = raw[:, j]
    return p


def _trainable(y: np.ndarray) -> np.ndarray:
    """Mask of the samples whose class has at least MIN_PER_CLASS samples."""
    classes, counts = np.unique(y, return_counts=True)
    keep = set(classes[counts >= MIN_PER_CLASS].tolist())
    return np.array([v in keep for v in y], dtype=bool)


@dataclass
class SupervisedModels:
    """Laser and vision classifiers plus the fusion weights P(M_k | f) = ``weights``."""

    laser_name: str = "svm"
    vision_name: str = "logitboost"
    weights: dict[str, float] = field(default_factory=lambda: {"laser": 0.5, "vision": 0.5})
    laser_columns: list[int] | None = None
    laser_: object | None = None
    vision_: object | None = None
    vision_features_: object | None = None
    prior_: np.ndarray = field(default_factory=lambda: np.full(len(LABELS), 1.0 / len(LABELS)))
    notes_: list[str] = field(default_factory=list)

    def fit(self, X_laser: np.ndarray, y_laser: np.ndarray, X_vision: np.ndarray | None,
            y_vision: np.ndarray | None, cfg: ClassifierConfig, vision_features=None) -> SupervisedModels:
        """Train on self-labelled samples; a model with fewer than two trainable classes is
        left out (and the fused posterior falls back on the other, or on the label prior)."""
        y_laser = np.asarray(y_laser, dtype=object)
        if y_laser.size:
            counts = np.array([(y_laser == c).sum() for c in LABELS], dtype=np.float64)
            self.prior_ = (counts + 1.0) / (counts.sum() + len(LABELS))
        self.laser_ = self._fit_one(self.laser_name, self._laser_view(X_laser), y_laser, cfg, "laser")
        self.vision_features_ = vision_features
        if X_vision is not None and y_vision is not None and len(y_vision):
            self.vision_ = self._fit_one(self.vision_name, X_vision, np.asarray(y_vision, dtype=object), cfg,
                                         "vision")
        else:
            self.vision_ = None
            self.notes_.append("vision: no training ROI")
        return self

    def _fit_one(self, name: str, X: np.ndarray, y: np.ndarray, cfg: ClassifierConfig, what: str):
        keep = _trainable(y)
        if len(np.unique(y[keep])) < 2:
            self.notes_.append(f"{what}: fewer than two classes with {MIN_PER_CLASS}+ samples; not trained")
            log.warning("%s classifier not trained: fewer than two classes with %d+ samples", what, MIN_PER_CLASS)
            return None
        est = classifier_from_config(name, cfg, what)
        return est.fit(X[keep], y[keep].astype(str))

    def _laser_view(self, X: np.ndarray) -> np.ndarray:
        return X if self.laser_columns is None else X[:, self.laser_columns]

    def predict_laser(self, X: np.ndarray) -> np.ndarray | None:
        """``X`` (n, ``features.laser.N_FEATURES``) all laser features; the model sees its ``laser_columns``."""
        return None if self.laser_ is None else expand_proba(self.laser_, self._laser_view(X))

    def predict_vision(self, X: np.ndarray) -> np.ndarray | None:
        return None if self.vision_ is None else expand_proba(self.vision_, X)

    def fuse(self, p_laser: np.ndarray | None, p_vision: np.ndarray | None, n: int) -> np.ndarray:
        """Eq. (10) with constant P(M_k | f); rows without a model's output use the others."""
        probas, weights = [], []
        for p, w in ((p_laser, self.weights.get("laser", 0.5)), (p_vision, self.weights.get("vision", 0.5))):
            if p is not None:
                probas.append(p)
                weights.append(w)
        if not probas:
            return np.tile(self.prior_, (n, 1))
        return bayesian_average(probas, np.asarray(weights, dtype=np.float64))

    # -- persistence -------------------------------------------------------------------------
    def save(self, model_dir: Path) -> None:
        model_dir.mkdir(parents=True, exist_ok=True)
        from trackstamp.features.laser import FEATURE_NAMES as LASER_FEATURES
        from trackstamp.features.laser import LAYOUT_VERSION as LASER_LAYOUT

        meta = {"laser_name": self.laser_name, "vision_name": self.vision_name, "weights": self.weights,
                "laser_columns": self.laser_columns, "laser_layout": LASER_LAYOUT,
                "laser_features": list(LASER_FEATURES),
                "prior": self.prior_.tolist(), "labels": list(LABELS), "notes": self.notes_,
                "laser": self.laser_ is not None, "vision": self.vision_ is not None}
        if self.laser_ is not None:
            save_model(self.laser_, model_dir / "laser.skops")
        if self.vision_ is not None:
            save_model(self.vision_, model_dir / "vision.skops")
        if self.vision_features_ is not None:
            save_vision_features(self.vision_features_, model_dir / "vision_features.npz")
        (model_dir / "models.json").write_text(json.dumps(meta, indent=2))

    @classmethod
    def load(cls, model_dir: Path) -> SupervisedModels:
        model_dir = Path(model_dir)
        meta_path = model_dir / "models.json"
        try:
            meta = json.loads(meta_path.read_text())
        except (OSError, ValueError):
            raise InputError("not a model folder (no readable models.json)", path=model_dir) from None
        _check_laser_layout(meta, meta_path)
        m = cls(meta["laser_name"], meta["vision_name"], dict(meta["weights"]), meta.get("laser_columns"))
        m.prior_ = np.asarray(meta["prior"], dtype=np.float64)
        if meta.get("laser"):
            m.laser_ = load_model(model_dir / "laser.skops")
        if meta.get("vision"):
            m.vision_ = load_model(model_dir / "vision.skops")
            m.vision_features_ = load_vision_features(model_dir / "vision_features.npz")
        return m


def _check_laser_layout(meta: dict, path: Path) -> None:
    """Refuse a model folder whose laser features are not this version's (``features.laser.LAYOUT_VERSION``):
    its ``laser_columns`` and laser model index another feature vector. Folders written before
    the layout was recorded are layout 1 (the paper's 11 features)."""
    from trackstamp.features.laser import FEATURE_NAMES as LASER_FEATURES
    from trackstamp.features.laser import LAYOUT_VERSION as LASER_LAYOUT

    layout = meta.get("laser_layout", 1)
    names = meta.get("laser_features")
    if layout != LASER_LAYOUT or (names is not None and list(names) != list(LASER_FEATURES)):
        n = len(names) if names is not None else 11
        raise InputError(f"laser model of feature layout {layout} ({n} features); this version computes layout "
                         f"{LASER_LAYOUT} ({len(LASER_FEATURES)} features): retrain (run without --model)", path=path)
    cols = meta.get("laser_columns")
    if cols is not None and any(not isinstance(c, int) or not 0 <= c < len(LASER_FEATURES) for c in cols):
        raise InputError(f"laser_columns {cols} outside the {len(LASER_FEATURES)} laser features", path=path)


def save_vision_features(vf, path: Path) -> None:
    """The fitted vision transformer as plain arrays: its parameters (JSON) and vocabulary."""
    np.savez(path, params=np.array(json.dumps(vf.get_params())), vocabulary=vf.vocabulary_)


def load_vision_features(path: Path):
    from trackstamp.features.vision import LAYOUT_VERSION, VisionFeatures

    try:
        with np.load(path, allow_pickle=False) as z:
            params = json.loads(str(z["params"]))
            vocabulary = np.asarray(z["vocabulary"])
    except (OSError, KeyError, ValueError) as e:
        raise InputError(f"unreadable vision feature model ({type(e).__name__})", path=path) from None
    params.setdefault("layout", 1)  # folders written before the layout was recorded
    if params["layout"] != LAYOUT_VERSION:
        raise InputError(f"vision feature model of layout {params['layout']}; this version computes "
                         f"layout {LAYOUT_VERSION} (the 940 crop features and the ROI box's size): retrain "
                         f"(run without --model)", path=path)
    vf = VisionFeatures(**params)
    vf.vocabulary_ = vocabulary
    vf.n_features_out_ = vf.n_features_out
    return vf


def combine_track_posteriors(track_ids: np.ndarray, p: np.ndarray, all_track_ids: np.ndarray,
                             prior: np.ndarray, floor: float = 1e-3) -> np.ndarray:
    """A track's posterior from its samples': the normalised product of the sample posteriors
    (sum of log-probabilities, each floored at ``floor`` so one confident mistake cannot veto),
    i.e. the samples taken as independent evidence. Tracks with no sample get ``prior``."""
    order = {t: i for i, t in enumerate(all_track_ids.tolist())}
    logp = np.zeros((all_track_ids.size, p.shape[1]))
    n = np.zeros(all_track_ids.size)
    if len(track_ids):
        rows = np.array([order[t] for t in track_ids.tolist()], dtype=np.int64)
        np.add.at(logp, rows, np.log(np.clip(p, floor, 1.0)))
        np.add.at(n, rows, 1.0)
    logp[n == 0] = np.log(prior)
    logp -= logp.max(axis=1, keepdims=True)
    out = np.exp(logp)
    return out / out.sum(axis=1, keepdims=True)
