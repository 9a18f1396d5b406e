"""The design profile: what the small annotated design set fixes for every later run (§4.4).

A JSON file holding the chosen stamp-feature subset, the feature scaler, one prototype per
class in the scaled subset space (to name unsupervised clusters), the HMM transition matrix
(learned by the tracking stage's ``learn_transition_matrix``), room for the fusion weights,
the class shares of the design set, a summary of the subset search, and provenance (scenario,
seeds, number of tracks). Optionally the per-class covariances in the scaled space (the
anchors of ``AnchoredGaussianMixture``), the features taken as log(1 + x) before scaling, the
subset's covariates (viewing conditions the class Gaussians are conditioned on,
``stamps.features.COVARIATE_NAMES``), and ``design_class_stats``: each class's mean and
covariance over ALL stamp features (not only the subset), in raw units and with the log
features taken as log(1 + x), so that an EM on any other subset can start from the design
classes (Fig. 6's "em_design", ``design_class_gaussians``). ``learn_profile`` builds one from annotated design tracks;
``restrict_profile`` re-makes one for another labelling subset from its ``design_class_stats``;
``load_default_profile`` reads the one shipped in the package (``trackstamp/data``).

The shipped profile (session 14): ``tools/make_default_profile.py`` at 225e453 (design seeds 0-4,
8 min, 1045 labelled tracks; the rule picked {across_extent, along_extent} + median_range), then
restricted to {max_speed, across_extent, along_extent} + median_range by
``restrict_profile(load_default_profile(), ("max_speed", "across_extent", "along_extent"))`` from
its own class statistics (its A, fusion weights and statistics unchanged; figures in
``learning/unsupervised.py``). Rerunning the tool on the current front end picks {min_asp_ratio,
max_asp_ratio, max_speed, across, along} + range, which was measured worse on campus 3101/3102
(same module doc): do not ship such a rerun without measuring it.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, field, replace
from importlib import resources
from pathlib import Path

import numpy as np
import pandas as pd

from trackstamp.errors import InputError
from trackstamp.io.atomic import atomic_path
from trackstamp.learning.clustering import class_gaussians
from trackstamp.learning.selection import (
    SEARCH_METHODS,
    best_balanced_subset_within_se,
    best_subset,
    best_subset_within_se,
    log_columns,
    subset_accuracy,
    subset_search,
    summary,
    transfer_search,
)
from trackstamp.records import LABELS
from trackstamp.stamps.features import ALL_FEATURE_NAMES, COVARIATE_NAMES, FEATURE_NAMES

PROFILE_VERSION = 1
DEFAULT_PROFILE_NAME = "default_profile.json"


@dataclass(frozen=True)
class DesignProfile:
    """Design-set choices. Vectors are tuples in ``feature_subset`` order.

    ``prototypes[label]`` is the mean of that class's design tracks after scaling with
    ``(x - scaler_mean) / scaler_scale``; ``transition_matrix[i][j] = P(X_k = j | X_{k-1} = i)``
    over (Persistent, Unpersistent); ``fusion_weights`` maps model names to P(M_k | f).
    ``class_covariances[label]`` (k x k nested lists) is that class's covariance in the same
    scaled space (empty: not learned); ``log_features`` are the subset's features replaced by
    log(1 + x) before scaling; ``covariate_features`` are features of the subset (the last ones)
    that the anchored mixture conditions on instead of using as class evidence.
    """

    feature_subset: tuple[str, ...]
    scaler_mean: tuple[float, ...]
    scaler_scale: tuple[float, ...]
    prototypes: dict[str, tuple[float, ...]]
    transition_matrix: tuple[tuple[float, float], tuple[float, float]]
    fusion_weights: dict[str, float] = field(default_factory=dict)
    class_fractions: dict[str, float] = field(default_factory=dict)
    selection: dict = field(default_factory=dict)
    provenance: dict = field(default_factory=dict)
    class_covariances: dict[str, tuple[tuple[float, ...], ...]] = field(default_factory=dict)
    log_features: tuple[str, ...] = ()
    covariate_features: tuple[str, ...] = ()
    design_class_stats: dict = field(default_factory=dict)
    version: int = PROFILE_VERSION

    def __post_init__(self) -> None:
        sub = tuple(str(s) for s in self.feature_subset)
        object.__setattr__(self, "feature_subset", sub)
        if not sub or len(set(sub)) != len(sub) or any(s not in ALL_FEATURE_NAMES for s in sub):
            raise ValueError(f"profile: feature_subset must be distinct names of {ALL_FEATURE_NAMES}")
        k = len(sub)
        mean = tuple(float(v) for v in self.scaler_mean)
        scale = tuple(float(v) for v in self.scaler_scale)
        if len(mean) != k or len(scale) != k:
            raise ValueError("profile: scaler_mean and scaler_scale need one value per feature")
        if not all(math.isfinite(v) for v in mean) or not all(math.isfinite(v) and v > 0
                                                                 for v in scale):
            raise ValueError("profile: scaler values must be finite, scales positive")
        object.__setattr__(self, "scaler_mean", mean)
        object.__setattr__(self, "scaler_scale", scale)
        protos = {str(c): tuple(float(v) for v in p) for c, p in dict(self.prototypes).items()}
        if not protos or any(c not in LABELS for c in protos):
            raise ValueError(f"profile: prototypes must be keyed by labels of {LABELS}")
        if any(len(p) != k or not all(math.isfinite(v) for v in p) for p in protos.values()):
            raise ValueError("profile: each prototype needs one finite value per feature")
        object.__setattr__(self, "prototypes", protos)
        covs = {}
        for c, m in dict(self.class_covariances).items():
            a = np.asarray(m, dtype=np.float64)
            if str(c) not in protos or a.shape != (k, k) or not np.all(np.isfinite(a)) or not np.allclose(a, a.T):
                raise ValueError("profile: class_covariances need a finite symmetric k x k matrix per "
                                 "prototype class")
            if np.linalg.eigvalsh(a).min() <= 0:
                raise ValueError(f"profile: class covariance of {c} is not positive definite")
            covs[str(c)] = tuple(tuple(r) for r in a.tolist())
        object.__setattr__(self, "class_covariances", covs)
        logf = tuple(str(n) for n in self.log_features)
        if any(n not in sub for n in logf):
            raise ValueError("profile: log_features must be features of the subset")
        object.__setattr__(self, "log_features", logf)
        covf = tuple(str(n) for n in self.covariate_features)
        if any(n not in sub for n in covf) or len(set(covf)) != len(covf) or len(covf) >= len(sub):
            raise ValueError("profile: covariate_features must be distinct features of the subset and leave "
                             "at least one feature that is not a covariate")
        object.__setattr__(self, "covariate_features", covf)
        object.__setattr__(self, "design_class_stats", _check_class_stats(self.design_class_stats))
        a = np.asarray(self.transition_matrix, dtype=np.float64)
        if a.shape != (2, 2) or not np.all(np.isfinite(a)) or np.any(a < 0) or not np.allclose(
                a.sum(axis=1), 1.0, atol=1e-6):
            raise ValueError("profile: transition_matrix must be a (2, 2) row-stochastic matrix")
        object.__setattr__(self, "transition_matrix",
                           (tuple(a[0].tolist()), tuple(a[1].tolist())))
        object.__setattr__(self, "fusion_weights",
                           {str(m): float(w) for m, w in dict(self.fusion_weights).items()})
        object.__setattr__(self, "class_fractions",
                           {str(m): float(w) for m, w in dict(self.class_fractions).items()})

    # -- use ---------------------------------------------------------------------------------
    @property
    def labels(self) -> tuple[str, ...]:
        """The classes with a prototype, in ``LABELS`` order."""
        return tuple(c for c in LABELS if c in self.prototypes)

    def prototype_matrix(self) -> np.ndarray:
        """(n_labels, k) prototypes in ``labels`` order."""
        return np.array([self.prototypes[c] for c in self.labels])

    @property
    def has_class_covariances(self) -> bool:
        return all(c in self.class_covariances for c in self.labels)

    def covariance_array(self) -> np.ndarray:
        """(n_labels, k, k) class covariances in ``labels`` order (KeyError if not learned)."""
        return np.array([self.class_covariances[c] for c in self.labels], dtype=np.float64)

    def transform(self, features: pd.DataFrame | np.ndarray) -> np.ndarray:
        """(n, k) scaled subset features. A DataFrame is indexed by name (it may hold all 9
        features); an array must already hold the subset's columns in order."""
        if isinstance(features, pd.DataFrame):
            missing = [c for c in self.feature_subset if c not in features.columns]
            if missing:
                raise ValueError(f"features lack the profile's columns {missing}")
            x = features.loc[:, list(self.feature_subset)].to_numpy(dtype=np.float64)
        else:
            x = np.asarray(features, dtype=np.float64).reshape(-1, len(self.feature_subset))
        if self.log_features:
            x = log_columns(x, self.feature_subset, self.log_features)
        return (x - np.array(self.scaler_mean)) / np.array(self.scaler_scale)

    @property
    def covariate_indices(self) -> tuple[int, ...]:
        """Columns of ``transform``'s output that are covariates (``covariate_features``)."""
        return tuple(self.feature_subset.index(n) for n in self.covariate_features)

    def design_class_gaussians(self, names: Sequence[str], log_features: Sequence[str] = ()
                               ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(means (C, k), covariances (C, k, k), weights (C,)) of the design classes (``labels``
        order) over the features ``names``, in raw units, or with the features of
        ``log_features`` taken as log(1 + x) (these must be exactly the stored log block's
        log features among ``names``). KeyError when the profile has no such statistics (an
        older profile: rebuild it with tools/make_default_profile.py)."""
        st = self.design_class_stats
        if not st:
            raise KeyError("the design profile has no per-class statistics of all features (design_class_stats)")
        names = [str(n) for n in names]
        missing = [n for n in names if n not in st["names"]]
        if missing:
            raise KeyError(f"design_class_stats lack the features {missing}")
        logf = tuple(n for n in names if n in tuple(log_features))
        block = st["raw"] if not logf else st["log"]
        if logf and tuple(n for n in names if n in st["log"]["log_features"]) != logf:
            raise KeyError(f"design_class_stats were taken with log features {st['log']['log_features']}, "
                           f"not {list(logf)}")
        idx = [st["names"].index(n) for n in names]
        mu = np.array([np.asarray(block["means"][c])[idx] for c in self.labels])
        cov = np.array([np.asarray(block["covariances"][c])[np.ix_(idx, idx)] for c in self.labels])
        w = np.array([float(st["fractions"][c]) for c in self.labels])
        return mu, cov, w / w.sum()

    def transition_array(self) -> np.ndarray:
        return np.array(self.transition_matrix)

    def with_updates(self, **changes) -> DesignProfile:
        """A copy with fields replaced (e.g. ``fusion_weights`` once they are learned)."""
        return replace(self, **changes)

    # -- files -------------------------------------------------------------------------------
    def to_dict(self) -> dict:
        d = asdict(self)
        d["feature_subset"] = list(self.feature_subset)
        d["scaler_mean"] = list(self.scaler_mean)
        d["scaler_scale"] = list(self.scaler_scale)
        d["prototypes"] = {c: list(p) for c, p in self.prototypes.items()}
        d["transition_matrix"] = [list(r) for r in self.transition_matrix]
        d["class_covariances"] = {c: [list(r) for r in m] for c, m in self.class_covariances.items()}
        d["log_features"] = list(self.log_features)
        d["covariate_features"] = list(self.covariate_features)
        return _jsonable(d)

    @staticmethod
    def from_dict(d: Mapping) -> DesignProfile:
        known = {"feature_subset", "scaler_mean", "scaler_scale", "prototypes",
                 "transition_matrix", "fusion_weights", "class_fractions", "selection",
                 "provenance", "version", "class_covariances", "log_features",
                 "covariate_features", "design_class_stats"}
        unknown = set(d) - known
        if unknown:
            raise ValueError(f"profile: unknown fields {sorted(unknown)}")
        if int(d.get("version", PROFILE_VERSION)) > PROFILE_VERSION:
            raise ValueError(f"profile: version {d['version']} is newer than {PROFILE_VERSION}")
        return DesignProfile(**{k: d[k] for k in d})

    def to_json(self, path: Path | str) -> Path:
        """Write atomically (temporary file, then rename); returns the path."""
        path = Path(path)
        text = json.dumps(self.to_dict(), indent=2, sort_keys=False) + "\n"
        with atomic_path(path) as tmp:
            tmp.write_text(text)
        return path

    @staticmethod
    def from_json(path: Path | str) -> DesignProfile:
        """Read a profile; a missing, unreadable or invalid file raises InputError."""
        path = Path(path)
        if not path.is_file():
            raise InputError("design profile not found", path=path)
        try:
            data = json.loads(path.read_text())
        except (OSError, UnicodeDecodeError, json.JSONDecodeError) as e:
            raise InputError(f"not a readable JSON design profile ({e})", path=path) from None
        if not isinstance(data, dict):
            raise InputError("a design profile must be a JSON object", path=path)
        try:
            return DesignProfile.from_dict(data)
        except (TypeError, ValueError) as e:
            raise InputError(f"invalid design profile: {e}", path=path) from None


def _check_class_stats(st: Mapping) -> dict:
    """Validated copy of ``design_class_stats`` (empty allowed): {"names": [...], "fractions":
    {class: share}, "raw" and "log": {"log_features": [...], "means": {class: (k,)},
    "covariances": {class: (k, k)}}} with finite values and symmetric, positive semi-definite
    covariances (compactness and connectivity are exactly collinear, so a covariance over all
    features is singular)."""
    if not st:
        return {}
    try:
        names = [str(n) for n in st["names"]]
        k = len(names)
        out = {"names": names, "fractions": {str(c): float(v) for c, v in dict(st["fractions"]).items()}}
        for b in ("raw", "log"):
            blk = st[b]
            means = {str(c): [float(v) for v in m] for c, m in dict(blk["means"]).items()}
            covs = {}
            for c, m in dict(blk["covariances"]).items():
                a = np.asarray(m, dtype=np.float64)
                if a.shape != (k, k) or not np.all(np.isfinite(a)) or not np.allclose(a, a.T) \
                        or np.linalg.eigvalsh(a).min() < -1e-9 * max(1.0, float(np.abs(a).max())):
                    raise ValueError(f"{b} covariance of {c} is not a finite symmetric PSD {k} x {k} matrix")
                covs[str(c)] = a.tolist()
            if set(means) != set(covs) or set(means) != set(out["fractions"]) \
                    or any(len(m) != k or not all(math.isfinite(v) for v in m) for m in means.values()):
                raise ValueError(f"{b} means need {k} finite values for each class of the fractions")
            logf = [str(n) for n in blk.get("log_features", [])]
            if any(n not in names for n in logf) or (b == "raw" and logf):
                raise ValueError("log features must be among the names (none in the raw block)")
            out[b] = {"log_features": logf, "means": means, "covariances": covs}
    except (KeyError, TypeError) as e:
        raise ValueError(f"profile: design_class_stats malformed ({e})") from None
    except ValueError as e:
        raise ValueError(f"profile: design_class_stats: {e}") from None
    return out


def design_class_stats(features: pd.DataFrame, labels: np.ndarray, log_features: Sequence[str] = ()) -> dict:
    """``DesignProfile.design_class_stats`` of labelled design tracks: per class of ``LABELS``
    (all must be present), the mean and covariance (ddof 1) of every ``ALL_FEATURE_NAMES``
    column of ``features``, raw and with ``log_features`` as log(1 + x), and the class shares;
    rows with a non-finite value are left out."""
    names = [n for n in ALL_FEATURE_NAMES if n in features.columns]
    x = features.loc[:, names].to_numpy(dtype=np.float64)
    y = np.asarray(labels, dtype=object)
    ok = np.all(np.isfinite(x), axis=1)
    x, y = x[ok], y[ok]
    logf = [n for n in names if n in tuple(log_features)]
    out: dict = {"names": names, "fractions": {c: float(np.mean(y == c)) for c in LABELS}}
    for b, xb in (("raw", x), ("log", log_columns(x, names, tuple(logf)))):
        means, covs = {}, {}
        for c in LABELS:
            m = y == c
            if m.sum() < 2:
                raise ValueError(f"design_class_stats: class {c} needs at least 2 tracks")
            means[c] = xb[m].mean(axis=0).tolist()
            cv = np.cov(xb[m].T).reshape(len(names), len(names))
            covs[c] = (0.5 * (cv + cv.T)).tolist()
        out[b] = {"log_features": logf if b == "log" else [], "means": means, "covariances": covs}
    return out


def restrict_profile(profile: DesignProfile, subset: Sequence[str], *, reg: float = 1e-3,
                     note: str = "") -> DesignProfile:
    """The profile re-made for another labelling subset from its own ``design_class_stats``:
    ``subset`` (searched features) plus the profile's covariates, the profile's log features among
    them taken as log(1 + x); prototypes and class covariances as ``learn_profile`` makes them
    (class means and covariances in the scaled space, ``reg`` on the covariance diagonal, as
    ``class_gaussians``). Everything else (A, fusion weights, class shares, the statistics
    themselves, provenance) is kept; ``selection`` records the subset it replaced and ``note``.

    Why: the design tracks' class statistics of every feature are stored, so choosing another
    subset for the labeller needs no re-streaming of the design logs. The scaler is the mean and
    standard deviation of the class-share mixture of these statistics: ``learn_profile``'s (over
    the labelled design tracks) but for the classes' ddof-1 covariances; the anchored EM is
    unchanged by such a rescaling (but for ``reg`` and its own ``reg_covar``, both relative to
    the scale), so the labels are those of ``learn_profile`` with the same subset forced (the
    shipped profile re-made for its own subset this way: the same fold labels, 0 of 2560 / 2280
    differing, campus 3201/3202 / 3401/3402). Raises KeyError when the profile has no statistics or lacks
    a feature, ValueError for an empty or unknown subset."""
    sub = tuple(str(n) for n in subset if n not in profile.covariate_features)
    if not sub or any(n not in ALL_FEATURE_NAMES for n in sub) or len(set(sub)) != len(sub):
        raise ValueError(f"restrict_profile: subset must be distinct names of {ALL_FEATURE_NAMES}, got {tuple(subset)}")
    full = sub + tuple(profile.covariate_features)
    st = profile.design_class_stats
    logf = tuple(n for n in full if st and n in st["log"]["log_features"])
    mu, cov, w = profile.design_class_gaussians(full, logf)
    mean = (w[:, None] * mu).sum(axis=0)
    spread = mu - mean
    var = (w[:, None, None] * (cov + np.einsum("ci,cj->cij", spread, spread))).sum(axis=0)
    scale = np.sqrt(np.clip(np.diag(var), 0.0, None))
    scale = np.where(scale > 1e-12, scale, 1.0)
    z = spread / scale
    zc = cov / np.outer(scale, scale)[None] + reg * np.eye(len(full))[None]
    sel = {"restricted_from": list(profile.feature_subset), "rule": "restrict_profile (design_class_stats)",
           "previous_selection": profile.selection}
    if note:
        sel["note"] = note
    return profile.with_updates(
        feature_subset=full, scaler_mean=tuple(mean.tolist()), scaler_scale=tuple(scale.tolist()),
        prototypes={c: tuple(z[i].tolist()) for i, c in enumerate(profile.labels)},
        class_covariances={c: (0.5 * (zc[i] + zc[i].T)).tolist() for i, c in enumerate(profile.labels)},
        log_features=logf, selection=_jsonable(sel))


def _jsonable(v):
    if isinstance(v, dict):
        return {str(k): _jsonable(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_jsonable(x) for x in v]
    if isinstance(v, np.generic):
        return v.item()
    if isinstance(v, np.ndarray):
        return _jsonable(v.tolist())
    if isinstance(v, float) and not math.isfinite(v):
        return None
    return v


def default_profile_path() -> Path:
    """Where the packaged default profile lives (``trackstamp/data/default_profile.json``)."""
    return Path(str(resources.files("trackstamp") / "data" / DEFAULT_PROFILE_NAME))


def load_default_profile() -> DesignProfile:
    """The profile shipped in the package, learned from the ``design`` scenario.

    Raises InputError if it has not been generated (``trackstamp design`` writes one)."""
    path = default_profile_path()
    if not path.is_file():
        raise InputError("the packaged default design profile is missing; build one with "
                         "`trackstamp design LOG --groundtruth GT --out PROFILE`", path=path)
    return DesignProfile.from_json(path)


def _transfer_row(table: pd.DataFrame, subset: Sequence[str], method: str) -> dict:
    """The chosen subset's leave-one-log-out scores (accuracy, and per class when the table has them)."""
    want = set(subset)
    row = table[(table["method"] == method) & (table["subset"].map(set) == want)].iloc[0]
    keys = ["accuracy", "balanced_accuracy", "worst_recall", "log_balanced"] + [f"recall_{c}" for c in LABELS]
    return {k: (list(row[k]) if k == "log_balanced" else float(row[k])) for k in keys if k in table.columns}


def class_prototypes(z: np.ndarray, labels: np.ndarray) -> dict[str, tuple[float, ...]]:
    """Per-class means of scaled features ``z`` (n, k), for the classes of ``LABELS`` present."""
    return {c: tuple(z[labels == c].mean(axis=0).tolist()) for c in LABELS if np.any(labels == c)}


def learn_profile(
    features: pd.DataFrame,
    true_labels: Sequence[str] | np.ndarray,
    transition_matrix: np.ndarray,
    *,
    method: str = "em",
    methods: Sequence[str] = SEARCH_METHODS,
    search_table: pd.DataFrame | None = None,
    n_jobs: int = 2,
    random_state: int = 0,
    n_init: int = 3,
    fusion_weights: Mapping[str, float] | None = None,
    provenance: Mapping | None = None,
    selection: str = "insample",
    groups: Sequence | np.ndarray | None = None,
    log_features: Sequence[str] = (),
    prior_strength: float = 100.0,
    feature_names: Sequence[str] = FEATURE_NAMES,
    subset_rule: str = "best",
    forced_features: Sequence[str] = (),
    covariate_names: Sequence[str] | None = None,
    prefer_features: Sequence[str] = (),
) -> DesignProfile:
    """Learn a profile from annotated design tracks.

    ``features`` (one row per persistent design track) holds the ``feature_names`` columns
    (default the paper's 9 ``FEATURE_NAMES``; any of ``ALL_FEATURE_NAMES``), whose subsets are
    searched;
    ``true_labels`` their classes; tracks of no class of ``LABELS`` (None, "": on no moving
    object) are left out of the class statistics (and, with ``selection="insample"``, of
    everything). ``selection``:

    * "insample": the paper's search (``subset_search``, or ``search_table``), the best
      ``method`` subset (ties: fewer features);
    * "transfer": ``transfer_search`` over ``groups`` (the log of each track), the best subset
      by leave-one-log-out accuracy of the anchored mixture (``prior_strength``).

    ``subset_rule``: "best" (the highest accuracy; ties: fewer features), "one_se" (the
    smallest subset within one standard error of the best, ``selection.best_subset_within_se``,
    the standard error from the number of labelled tracks) or, with "transfer" only,
    "balanced_one_se" (the same rule on the balanced accuracy, the mean of the class recalls,
    ``selection.best_balanced_subset_within_se``). The chosen subset's leave-one-log-out
    scores are recorded in ``selection["transfer_scores"]``. ``forced_features`` are in every
    subset considered (``transfer_search`` ``forced``; "insample": the table is restricted to the
    subsets holding them); ``prefer_features``, with "balanced_one_se", break the rule's choice
    among the subsets within one standard error towards those holding them
    (``best_balanced_subset_within_se`` ``prefer``).

    Covariates among ``feature_names`` (``covariate_names``; None: ``stamps.features.COVARIATE_NAMES``,
    the median range) are not searched: with "transfer" they are appended to every subset (``transfer_search``)
    and to the chosen one, and recorded in ``covariate_features``; "insample" leaves them out.

    ``log_features`` (those of the chosen subset are kept) are taken as log(1 + x) before the
    scaler, which is fitted on the labelled tracks; prototypes are the class means and
    ``class_covariances`` the class covariances in that scaled space. Raises ValueError if a
    class of ``LABELS`` has no track, or features are not finite.
    """
    y_all = np.asarray(true_labels, dtype=object)
    if y_all.shape != (len(features),):
        raise ValueError(f"learn_profile: {len(features)} tracks but {y_all.shape} labels")
    keep = np.isin(y_all, LABELS)
    feats = features.loc[keep].reset_index(drop=True)
    y = y_all[keep].astype(str)
    missing = [c for c in LABELS if not np.any(y == c)]
    if missing:
        raise ValueError(f"learn_profile: the design set has no track of class {missing}; "
                         f"all of {LABELS} are needed to name clusters")
    if selection == "transfer":
        if groups is None:
            raise ValueError("learn_profile: selection='transfer' needs the log (group) of each track")
        table = search_table if search_table is not None else transfer_search(
            features.reset_index(drop=True), y_all, np.asarray(groups), prior_strength=prior_strength,
            log_features=tuple(log_features), n_jobs=n_jobs, names=tuple(feature_names),
            forced=tuple(forced_features), covariates=covariate_names)
        method = "anchored_em"
    elif selection == "insample":
        # the paper's search: no covariates (free EM cannot condition on them)
        cov_names = COVARIATE_NAMES if covariate_names is None else tuple(covariate_names)
        feature_names = tuple(n for n in feature_names if n not in cov_names)
        searched = feats.copy()
        cols = [n for n in feature_names if n in searched.columns]
        searched[cols] = log_columns(searched[cols].to_numpy(dtype=np.float64), cols, tuple(log_features))
        table = search_table if search_table is not None else subset_search(
            searched, y, methods=methods, random_state=random_state, n_init=n_init, n_jobs=n_jobs,
            names=tuple(feature_names))
    else:
        raise ValueError(f"learn_profile: selection must be 'insample' or 'transfer', got {selection!r}")
    if forced_features:
        table = table[table["subset"].map(lambda sub: set(forced_features) <= set(sub))].reset_index(drop=True)
        if table.empty:
            raise ValueError(f"learn_profile: no searched subset holds the forced features {tuple(forced_features)}")
    if subset_rule == "best":
        subset, acc = best_subset(table, method)
    elif subset_rule == "one_se":
        subset, acc = best_subset_within_se(table, method, int(len(y)))
    elif subset_rule == "balanced_one_se":
        if selection != "transfer":
            raise ValueError("learn_profile: subset_rule 'balanced_one_se' needs selection='transfer'")
        subset, _ = best_balanced_subset_within_se(table, method, prefer=tuple(prefer_features))
        acc = subset_accuracy(table, subset, method)
    else:
        raise ValueError("learn_profile: subset_rule must be 'best', 'one_se' or 'balanced_one_se', "
                         f"got {subset_rule!r}")
    covf = tuple(table["covariates"].iloc[0]) if "covariates" in table.columns and len(table) else ()
    subset = tuple(subset) + tuple(n for n in covf if n not in subset)
    logf = tuple(n for n in subset if n in tuple(log_features))
    x = log_columns(feats.loc[:, list(subset)].to_numpy(dtype=np.float64), subset, logf)
    mean = x.mean(axis=0)
    scale = x.std(axis=0)
    scale = np.where(scale > 1e-12, scale, 1.0)
    z = (x - mean) / scale
    _, covs, _ = class_gaussians(z, y, LABELS)
    summ = summary(table)
    sel = {
        "method": method,
        "selection": selection,
        "subset_rule": subset_rule,
        "best_accuracy": float(best_subset(table, method)[1]),
        "searched_features": list(feature_names),
        "accuracy": acc,
        "per_method": {r["method"]: {"best_accuracy": r["best_accuracy"],
                                     "best_subset": list(r["best_subset"]),
                                     "median_accuracy": r["median_accuracy"],
                                     "max_speed_only": r["max_speed_only"]}
                       for _, r in summ.iterrows()},
        "max_speed_only": (subset_accuracy(table, ("max_speed",), method)
                           if (table["subset"].map(set) == {"max_speed"}).any() else None),
        "n_subsets": int((table["method"] == method).sum()),
    }
    if forced_features:
        sel["forced_features"] = list(forced_features)
    if prefer_features:
        sel["prefer_features"] = list(prefer_features)
    if selection == "transfer":
        sel["prior_strength"] = float(prior_strength)
        sel["transfer_scores"] = _transfer_row(table, tuple(n for n in subset if n not in covf), method)
        if "balanced_accuracy" in table.columns:
            sel["best_balanced_accuracy"] = float(table.loc[table["method"] == method, "balanced_accuracy"].max())
    prov = {"n_tracks": int(len(y)), "random_state": int(random_state)}
    prov.update(dict(provenance or {}))
    counts = {c: float(np.mean(y == c)) for c in LABELS}
    return DesignProfile(
        feature_subset=tuple(subset),
        scaler_mean=tuple(mean.tolist()),
        scaler_scale=tuple(scale.tolist()),
        prototypes=class_prototypes(z, y),
        transition_matrix=np.asarray(transition_matrix, dtype=np.float64),
        fusion_weights=dict(fusion_weights or {}),
        class_fractions=counts,
        selection=_jsonable(sel),
        provenance=_jsonable(prov),
        class_covariances={c: covs[i].tolist() for i, c in enumerate(LABELS)},
        log_features=logf,
        covariate_features=covf,
        design_class_stats=design_class_stats(feats, y, log_features),
    )
