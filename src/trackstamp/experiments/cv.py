"""Five-fold cross-validation by track (paper §5.2, §6): Tables 2, 3, 5–8, Fig. 8 and Table 4's times.

One set of folds serves every table: the folds split the *tracks* (``StratifiedGroupKFold``
on ``track_uid``, stratified by the track's true label), so no track has samples on both
sides. In each fold, as the paper does:

1. **Unsupervised labels inside the fold**: EM on the stamp features of the training fold's
   persistent tracks only, clusters named by the profile's prototypes (``labeller``). The
   clustering accuracy is that of these labels against the tracks' true labels.
2. Classifiers trained on the training fold's persistent-track samples, once with the
   unsupervised labels (UL: each sample gets its track's label) and once with the true
   labels (TL: each sample's own true label; samples on no labelled object are left out).
   Laser models train on all those samples, vision models on those with an ROI. The SVM's
   γ is the sensor's (``classifier_from_config(name, cfg, sensor)``: the paper's γ = 1 on the
   16 laser features, 1 / n_features on the 943 vision features, where γ = 1 is degenerate).
3. Accuracy always against the **true** labels of the test fold's samples:
   - *persistent* (Tables 2, 3, 5, 6): samples of persistent tracks with a stamp;
   - *general* (Tables 7, 8): samples of every track, persistent or not.
   Both restricted to samples with a camera ROI, since the paper's samples are laser +
   vision feature points; the general figure including the out-of-view samples (fused =
   laser alone there) is reported too.
4. Combined = Bayesian averaging (eq. 10) of the laser SVM and the vision model of the
   fusion (``classifier.vision_model``; the paper's LogitBoost by default), both UL, with the
   profile's constant model weights. "No speed" (Table 8) drops the laser features
   derived from speed (``features.laser.SPEED_FEATURES``: speed, max_speed and the four
   heading extents, whose heading is the velocity's direction) from the laser SVM.
5. Fig. 8: a share of the ROIs (the same nested sets in train and test) is corrupted (their
   rows of ``X_vision_corrupt``: the noise changes the crop's 940 columns, not its box's
   ``box_size`` columns, which the dataset computes from the same boxes for both);
   *supervised*: vision LogitBoost trained once on clean training data with true labels,
   tested on the corrupted test fold; *self-supervised*: retrained on the corrupted
   training fold with the fold's unsupervised labels, tested on the corrupted test fold. The
   retrainings learn from every camera frame of the training fold's persistent tracks: the samples'
   ROIs and, when the set keeps them (``dataset.ExtraRois``, ``CVSettings.fig8_every_frame``), the
   ROIs of the frames between the samples (the stream samples a track at most every 0.5 s, the
   camera runs at 5 Hz), each with its track's label, their corrupted share a prefix of an order of
   their own; the test rows are the samples as before. Measured (``_fig8``'s folds, self-supervised
   at 0 / 60 / 80 / 100 %, samples only → every frame, paired over the 5 folds, session 20): campus
   3201/3202 97.39/93.21/92.37/91.99 → 97.46/93.48/93.11/93.04 (+0.06 ± 0.25, +0.27 ± 0.49,
   +0.74 ± 0.29, +1.05 ± 0.46; 3, 3, 4, 4 of 5 folds up), 3401/3402 96.88/92.70/92.34/91.61 →
   97.07/93.60/92.90/92.47 (+0.18 ± 0.23, +0.90 ± 0.22, +0.56 ± 0.30, +0.86 ± 0.51; 3, 5, 4, 4 up);
   the true-label retraining at 100 % 92.99 → 93.13 and 92.01 → 92.75. Through the package (the set
   built again at cache version 11, the extra ROIs' own noise; ``run_cv``): 3201/3202 self-supervised
   97.46/93.65/93.11/93.22, true-label retraining 97.98/94.42/93.45/93.03, the SVM's curve
   (``self_supervised_vision_model``) 98.13/93.64/92.42/92.33; Tables unchanged but for the laser LD
   (TL / UL 95.20/95.09 → 95.10/95.10, the laser features' round-off, ``dataset``). The extra rows are ~1.8x
   the samples' ROIs of the training tracks (3201/3202: 4,300-4,500 beside ~2,450 per fold) and
   the retrainings take ~1.7x the time. The supervised curve keeps the samples only (Table 2's TL
   model). Measured there and not kept (LogitBoost sample weights, self-supervised at 0 / 100 %,
   paired): each sample weighted by its track's EM posterior +0.03 / +0.09 (3201/3202); per-track
   caps (weight min(1, 8 / the track's ROIs)) +0.02 / +0.45 on 3201/3202 but +0.18 / −0.48 on
   3401/3402; every frame with caps of 20 +0.39 / +0.34 (3401/3402, below every frame alone); the
   SVM as the retrained classifier (the fusion's ``vision_model``) +0.08 / −1.56 (3401/3402), so no
   inner choice of estimator was built. The labels' errors there: 0.3-0.9 % | 1.3-2.3 % of the
   training ROIs with a true label per fold (3201/3202 | 3401/3402; mostly bike ↔ pedestrian and
   bike → car, 5-15 tracks a fold), their tracks' EM posterior 0.91-0.99 against ~1.0 for the right
   ones, so a posterior threshold or weight cannot single them out.
   As in the paper's Fig. 8 the figure is the vision classifier on general samples; the
   combined classifier's curve is also computed, and a diagnostic that is not the paper's
   (``FIG8_CURVES``): the retraining with the *true* labels, which separates what the
   unsupervised labels cost from what the corrupted ROIs still carry.

By ground-truth object (``evaluation.fold_groups = "object"``, ``fold_groups``): a tracker that
loses an object and starts again makes several tracks of it (on campus 3101/3102, 212 of the 451
objects tracked have more than one track, 651 tracks), which the track folds may put on both sides,
so a fold can be tested on an object it trained on, with the labels the unsupervised step gave its
sibling tracks. Grouping by (log, object) forbids that. Measured (reproduce plan, 600 s campus,
laser SVM UL / vision LogitBoost UL / combined UL / general / no speed, track -> object folds):
3201/3202 95.5 / 96.5 / 98.4 / 97.9 / 96.8 -> 95.6 / 95.5 / 98.3 / 97.8 / 96.9 %; 3101/3102
93.1 / 93.8 / 95.5 / 94.4 / 92.2 -> 93.2 / 93.3 / 96.6 / 95.2 / 91.4 %, the laser SVM's fold sd
2.3 -> 6.3 (the fold holding all six tracks of 3101's fast motorbike, object 73, none of them
in its training folds, drops to 82 %, the motorbike called pedestrian or car; bikes called car
overall fall 18 -> 7 %, as no sibling track labelled car is learned from).
The leak works both ways and is within the spread on these pairs; the default stays the paper's
split by track, so the figures compare with the paper's.

Folds run in parallel (joblib, ``n_jobs``) with BLAS limited to one thread per worker; each
fold's Tables part and Fig. 8 part are separate tasks (``FOLD_PARTS``), so that five folds keep
two workers busy. The features are computed once, before the CV (``dataset``); a fold only
indexes rows.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from functools import partial

import numpy as np
import pandas as pd

from trackstamp.records import LABELS

log = logging.getLogger(__name__)

CLASSIFIERS: tuple[str, ...] = ("logitboost", "svm", "ld")
SENSORS: tuple[str, ...] = ("laser", "vision")
MIN_PER_CLASS = 5
DEFAULT_SHARES: tuple[float, ...] = (0.0, 0.2, 0.4, 0.6, 0.8, 1.0)


def track_folds(track_uid: np.ndarray, strata: np.ndarray, n_folds: int = 5, random_state: int = 0
                ) -> list[tuple[np.ndarray, np.ndarray]]:
    """(train_rows, test_rows) per fold over the rows given: whole tracks on one side only
    (``track_uid`` may be any group key per row, e.g. ``fold_groups``'s objects).

    ``strata``: a label per row (the track's true label, or anything for none), for class
    balance across folds. Uses ``StratifiedGroupKFold`` (shuffled, seeded).
    """
    from sklearn.model_selection import GroupKFold, StratifiedGroupKFold

    track_uid = np.asarray(track_uid)
    strata = np.asarray([str(s) for s in strata])
    n_groups = np.unique(track_uid).size
    if n_groups < n_folds:
        raise ValueError(f"{n_groups} tracks cannot make {n_folds} folds")
    _, counts = np.unique(strata, return_counts=True)
    if counts.min() >= n_folds:
        splitter = StratifiedGroupKFold(n_splits=n_folds, shuffle=True, random_state=random_state)
    else:  # a rare stratum cannot be spread over every fold
        splitter = GroupKFold(n_splits=n_folds, shuffle=True, random_state=random_state)
    return [(tr, te) for tr, te in splitter.split(np.zeros(len(track_uid)), strata, groups=track_uid)]


FOLD_GROUPS: tuple[str, ...] = ("track", "object")
"""What the folds keep on one side (``fold_groups``): each track, or each ground-truth object."""


def fold_groups(samples: pd.DataFrame, tracks: pd.DataFrame, by: str = "track") -> np.ndarray:
    """(n,) the group of each sample row that the folds keep whole.

    ``"track"``: its ``track_uid``. ``"object"``: its track's majority ground-truth object within its
    log (``tracks`` column ``gt_object_id``), so that the tracks of one object (the tracker lost it and
    started again) land in one fold and no fold is tested on an object it was trained on; a track on
    no object stays a group of its own. Only the evaluation's split uses the truth, as the strata do.
    """
    if by not in FOLD_GROUPS:
        raise ValueError(f"fold_groups: by must be one of {FOLD_GROUPS}, got {by!r}")
    uid = samples["track_uid"].to_numpy()
    if by == "track":
        return uid
    if "gt_object_id" not in tracks:
        raise ValueError("fold_groups: by='object' needs the tracks' gt_object_id (evaluation sets cached "
                         "before dataset.CACHE_VERSION 6 lack it: build the set again)")
    oid = tracks.set_index("track_uid")["gt_object_id"].reindex(uid).to_numpy(dtype=object)
    logs = samples["log"].to_numpy()
    return np.array([f"object {lg}/{o}" if o is not None and o == o else f"track {u}"
                     for lg, o, u in zip(logs.tolist(), oid.tolist(), uid.tolist(), strict=True)], dtype=object)


def profile_labeller(features: pd.DataFrame, *, profile, **label_kw) -> np.ndarray:
    """The pipeline's unsupervised labels (``learning.unsupervised.label_tracks`` on the
    profile's subset, prototype names); ``label_kw`` as the pipeline passes them
    (``config.clustering.label_kwargs()``)."""
    from trackstamp.learning.unsupervised import label_tracks

    labels, _ = label_tracks(features, profile, **label_kw)
    return np.asarray(labels, dtype=object)


@dataclass
class CVSettings:
    n_folds: int = 5
    random_state: int = 0
    shares: tuple[float, ...] = DEFAULT_SHARES
    classifiers: tuple[str, ...] = CLASSIFIERS
    n_jobs: int = 2
    corruption_seed: int = 9_000
    fig8_every_frame: bool = True
    """Fig. 8's retrainings also learn from the set's ROIs between the samples (``EvalDataset.extra``), if any."""


@dataclass
class FoldResult:
    fold: int
    accuracy: dict[str, float] = field(default_factory=dict)
    confusion: dict[str, np.ndarray] = field(default_factory=dict)
    fig8: dict[str, list[float]] = field(default_factory=dict)
    timings_s: dict[str, float] = field(default_factory=dict)
    counts: dict[str, int] = field(default_factory=dict)
    train_tracks: np.ndarray | None = None
    test_tracks: np.ndarray | None = None


# -- small helpers -----------------------------------------------------------------------
def _fit(name: str, X: np.ndarray, y: np.ndarray, cfg, sensor: str = "laser"):
    """A classifier on (X, y), classes with fewer than MIN_PER_CLASS samples left out;
    None when fewer than two classes remain. ``sensor`` picks the SVM's γ
    (``classifier_from_config``)."""
    from trackstamp.learning.classifiers import classifier_from_config

    y = np.asarray(y, dtype=object)
    classes, counts = np.unique(y.astype(str), return_counts=True)
    keep_cls = classes[counts >= MIN_PER_CLASS]
    keep = np.isin(y.astype(str), keep_cls)
    if keep_cls.size < 2:
        return None
    return classifier_from_config(name, cfg, sensor).fit(X[keep], y[keep].astype(str))


def _proba(est, X: np.ndarray, prior: np.ndarray) -> np.ndarray:
    from trackstamp.pipeline.classify import expand_proba

    if est is None:
        return np.tile(prior, (X.shape[0], 1))
    return expand_proba(est, X)


def _argmax_labels(p: np.ndarray) -> np.ndarray:
    return np.array(LABELS, dtype=object)[np.argmax(p, axis=1)] if len(p) else np.zeros(0, dtype=object)


def _accuracy(y_true: np.ndarray, p: np.ndarray) -> float:
    return float(np.mean(_argmax_labels(p) == np.asarray(y_true, dtype=object))) if len(p) else float("nan")


def _confusion(y_true: np.ndarray, p: np.ndarray) -> np.ndarray:
    pred = _argmax_labels(p)
    y = np.asarray(y_true, dtype=object)
    return np.array([[np.sum((y == a) & (pred == b)) for b in LABELS] for a in LABELS], dtype=np.int64)


def _prior(y: np.ndarray) -> np.ndarray:
    c = np.array([(np.asarray(y, dtype=object) == k).sum() for k in LABELS], dtype=np.float64)
    return (c + 1.0) / (c.sum() + len(LABELS))


# -- one fold ----------------------------------------------------------------------------
FOLD_PARTS: tuple[str, ...] = ("tables", "fig8")
"""A fold's work comes in two independent parts, run as separate joblib tasks so that the two
workers stay busy (5 whole folds on 2 workers would leave one idle for the last fold)."""


@dataclass
class _Fold:
    """What both parts of a fold share: masks over the samples and the fold's labels."""

    res: FoldResult
    gt: np.ndarray
    has_roi: np.ndarray
    ul: np.ndarray
    train_sets: dict[str, tuple[np.ndarray, np.ndarray]]
    test_pers: np.ndarray
    test_gen: np.ndarray
    test_all: np.ndarray
    priors: dict[str, np.ndarray]
    ul_tracks: pd.Series | None = None
    """The fold's unsupervised label by track_uid (the training fold's persistent tracks)."""


def _fold_context(fold: int, train_rows: np.ndarray, test_rows: np.ndarray, samples: pd.DataFrame,
                  stamp_features: pd.DataFrame, track_gt: pd.Series,
                  labeller: Callable[[pd.DataFrame], np.ndarray]) -> _Fold:
    """Step 1 of the module docstring: the fold's unsupervised labels, and the sample masks."""
    res = FoldResult(fold)
    uid = samples["track_uid"].to_numpy()
    train_tracks = np.unique(uid[train_rows])
    res.train_tracks, res.test_tracks = train_tracks, np.unique(uid[test_rows])

    # unsupervised labels of the training fold's persistent tracks, inside the fold
    feats = stamp_features[stamp_features.index.isin(train_tracks)]
    t = time.perf_counter()
    ul_tracks = pd.Series(labeller(feats) if len(feats) >= len(LABELS) else np.full(len(feats), None),
                          index=feats.index, dtype=object)
    res.timings_s["em_labelling_s"] = time.perf_counter() - t
    gt_of = track_gt.reindex(feats.index).to_numpy(dtype=object)
    have = pd.notna(gt_of)
    res.accuracy["clustering"] = float(np.mean(ul_tracks.to_numpy()[have] == gt_of[have])) if have.any() \
        else float("nan")
    if have.sum() >= 2:
        from trackstamp.learning.clustering import cluster_accuracy

        named = ul_tracks.to_numpy()[have]
        ok = pd.notna(named)
        # the clusters' quality apart from their naming: best one-to-one match to the truth
        res.accuracy["clustering_matched"] = float(cluster_accuracy(gt_of[have][ok].astype(str),
                                                                     named[ok].astype(str))) if ok.any() \
            else float("nan")
    res.counts["train_stamp_tracks"] = int(len(feats))
    res.counts["train_stamp_tracks_labelled"] = int(have.sum())

    gt = samples["gt_label"].to_numpy(dtype=object)
    has_gt = pd.notna(gt)
    has_roi = samples["has_roi"].to_numpy(dtype=bool)
    stamped = samples["has_stamp"].to_numpy(dtype=bool)
    tr_mask = np.zeros(len(samples), dtype=bool)
    tr_mask[train_rows] = True
    te_mask = np.zeros(len(samples), dtype=bool)
    te_mask[test_rows] = True
    ul = ul_tracks.reindex(uid).to_numpy(dtype=object)
    ul_ok = pd.notna(ul)

    def label_acc(m: np.ndarray) -> float:
        m = m & ul_ok & has_gt
        return float(np.mean(ul[m] == gt[m])) if m.any() else float("nan")

    res.accuracy["clustering_samples"] = label_acc(tr_mask)
    # the labels the vision classifiers learn from (training samples with an ROI): their
    # accuracy caps what any vision classifier trained on them can reach (Fig. 8)
    res.accuracy["clustering_samples_roi"] = label_acc(tr_mask & stamped & has_roi)

    train_sets = {"UL": (tr_mask & stamped & ul_ok, ul), "TL": (tr_mask & stamped & has_gt, gt)}
    test_pers = te_mask & stamped & has_gt & has_roi
    test_gen = te_mask & has_gt & has_roi
    test_all = te_mask & has_gt
    res.counts.update(test_persistent=int(test_pers.sum()), test_general=int(test_gen.sum()),
                      test_all=int(test_all.sum()), train_ul=int(train_sets["UL"][0].sum()))
    priors = {k: _prior(v[1][v[0]]) for k, v in train_sets.items()}
    return _Fold(res, gt, has_roi, ul, train_sets, test_pers, test_gen, test_all, priors, ul_tracks)


def run_fold(fold: int, train_rows: np.ndarray, test_rows: np.ndarray, samples: pd.DataFrame,
             X_laser: np.ndarray, X_vision: np.ndarray, X_corrupt: np.ndarray | None,
             stamp_features: pd.DataFrame, track_gt: pd.Series, labeller: Callable[[pd.DataFrame], np.ndarray],
             weights: Sequence[float], cfg, settings: CVSettings, parts: Sequence[str] = FOLD_PARTS,
             extra=None) -> FoldResult:
    """Everything one fold contributes (see the module docstring), or only some ``parts``
    (``"tables"``: Tables 2–8; ``"fig8"``: Fig. 8); ``merge_parts`` joins the pieces. ``extra``: the
    set's ROIs between the samples (``dataset.ExtraRois``) for Fig. 8's retrainings, or None."""
    from threadpoolctl import threadpool_limits

    with threadpool_limits(1):
        ctx = _fold_context(fold, train_rows, test_rows, samples, stamp_features, track_gt, labeller)
        w = np.asarray(weights, dtype=np.float64)
        if "tables" in parts:
            _tables(ctx, X_laser, X_vision, w, cfg, settings)
        if "fig8" in parts and X_corrupt is not None:
            _fig8(ctx, X_laser, X_vision, X_corrupt, w, cfg, settings, extra)
        return ctx.res


def merge_parts(pieces: Sequence[FoldResult]) -> FoldResult:
    """One FoldResult from the parts of one fold (the labels part is identical in each)."""
    out = pieces[0]
    for p in pieces[1:]:
        if p.fold != out.fold:
            raise ValueError(f"cannot merge fold {p.fold} into fold {out.fold}")
        out.accuracy.update(p.accuracy)
        out.confusion.update(p.confusion)
        out.fig8.update(p.fig8)
        out.timings_s.update(p.timings_s)
        out.counts.update(p.counts)
    return out


def _tables(ctx: _Fold, X_laser: np.ndarray, X_vision: np.ndarray, w: np.ndarray, cfg,
            settings: CVSettings) -> None:
    """Steps 2–4 of the module docstring: Tables 2, 3, 5–8."""
    from trackstamp.features.laser import FEATURE_NAMES as LASER_NAMES
    from trackstamp.features.laser import SPEED_FEATURES
    from trackstamp.learning.fusion import bayesian_average

    res, gt, has_roi, ul = ctx.res, ctx.gt, ctx.has_roi, ctx.ul
    train_sets, test_pers, test_gen, test_all, priors = (ctx.train_sets, ctx.test_pers, ctx.test_gen,
                                                         ctx.test_all, ctx.priors)
    # Table 2: every classifier on every sensor, UL and TL
    models: dict[str, object] = {}
    for lab, (m, y) in train_sets.items():
        for sensor in SENSORS:
            X = X_laser if sensor == "laser" else X_vision
            mm = m if sensor == "laser" else (m & has_roi)
            for name in settings.classifiers:
                t = time.perf_counter()
                est = _fit(name, X[mm], y[mm], cfg, sensor)
                t_fit = time.perf_counter() - t
                t = time.perf_counter()
                p = _proba(est, X[test_pers], priors[lab])
                t_inf = (time.perf_counter() - t) / max(1, int(test_pers.sum()))
                key = f"{name}_{sensor}_{lab}"
                models[key] = est
                res.accuracy[key] = _accuracy(gt[test_pers], p)
                res.timings_s[f"{key}_train_s"] = t_fit
                res.timings_s[f"{key}_infer_per_sample_s"] = t_inf

    # Table 3, 5, 6 (persistent) and 7, 8 (general): laser SVM UL + the vision model of the
    # fusion (``cfg.vision_model``: the paper's LogitBoost by default), both UL
    vision_name = getattr(cfg, "vision_model", "logitboost")
    laser_ul, vision_ul = models.get("svm_laser_UL"), models.get(f"{vision_name}_vision_UL")
    if laser_ul is None and "svm" not in settings.classifiers:
        laser_ul = _fit("svm", X_laser[train_sets["UL"][0]], ul[train_sets["UL"][0]], cfg)
    if vision_ul is None and vision_name not in settings.classifiers:
        vm = train_sets["UL"][0] & has_roi
        vision_ul = _fit(vision_name, X_vision[vm], ul[vm], cfg, "vision")
    speed_cols = [i for i, n in enumerate(LASER_NAMES) if n not in SPEED_FEATURES]
    m_ul = train_sets["UL"][0]
    t = time.perf_counter()
    laser_ns = _fit("svm", X_laser[m_ul][:, speed_cols], ul[m_ul], cfg)
    res.timings_s["svm_laser_no_speed_UL_train_s"] = time.perf_counter() - t
    pr = priors["UL"]

    def fused(rows: np.ndarray, laser_est=laser_ul, cols=None, Xv=X_vision, vis=vision_ul) -> np.ndarray:
        Xl = X_laser[rows] if cols is None else X_laser[rows][:, cols]
        pl = _proba(laser_est, Xl, pr)
        pv = np.full((int(rows.sum()), len(LABELS)), np.nan)
        r = has_roi[rows]
        if vis is not None and r.any():
            pv[r] = _proba(vis, Xv[rows][r], pr)
        return bayesian_average([pl, pv], w)

    for key, rows in (("combined_UL", test_pers), ("combined_general", test_gen),
                      ("combined_general_all", test_all)):
        p = fused(rows)
        res.accuracy[key] = _accuracy(gt[rows], p)
        res.confusion[key] = _confusion(gt[rows], p)
    # the fusion with each other vision classifier Table 2 trained (e.g. the SVM beside the
    # paper's LogitBoost): the same laser SVM, weights and rows, so the rows compare the models
    for other in settings.classifiers:
        if other != vision_name and f"{other}_vision_UL" in models:
            for key, rows in (("combined_UL", test_pers), ("combined_general", test_gen)):
                p = fused(rows, vis=models[f"{other}_vision_UL"])
                res.accuracy[f"{key}_with_{other}_vision"] = _accuracy(gt[rows], p)
    p = fused(test_gen, laser_ns, speed_cols)
    res.accuracy["no_speed_combined_general"] = _accuracy(gt[test_gen], p)
    res.confusion["no_speed_combined_general"] = _confusion(gt[test_gen], p)
    general = [("svm_laser_UL_general", laser_ul, X_laser), ("fused_vision_UL_general", vision_ul, X_vision)]
    if vision_name != "logitboost" and "logitboost_vision_UL" in models:
        general.append(("logitboost_vision_UL_general", models["logitboost_vision_UL"], X_vision))
    for key, est, X in general:
        res.accuracy[key] = _accuracy(gt[test_gen], _proba(est, X[test_gen], pr))
    if vision_name == "logitboost":
        res.accuracy["logitboost_vision_UL_general"] = res.accuracy["fused_vision_UL_general"]


FIG8_CURVES: tuple[str, ...] = ("supervised", "self_supervised", "combined_supervised", "combined_self_supervised",
                                "retrained_true_labels_diagnostic", "supervised_vision_model",
                                "self_supervised_vision_model")
"""Per corruption share: ``supervised`` (vision LogitBoost, the paper's, trained once, clean,
true labels), ``self_supervised`` (vision LogitBoost, retrained on the corrupted training fold
with the fold's unsupervised labels), their ``combined_*`` versions (with the laser SVM,
eq. 10), a **diagnostic** that is not the paper's: the vision LogitBoost retrained on the
corrupted training fold with the **true** labels (same rows as *supervised*), i.e. what the
retraining reaches when the labels are perfect; the gap to ``self_supervised`` is the cost of
the unsupervised labels, the gap to 100 % the information the corrupted ROIs still carry; and
``supervised_vision_model`` / ``self_supervised_vision_model``: the same two curves as the
paper's with the fusion's vision classifier (``classifier.vision_model``, the SVM by default;
equal to the LogitBoost curves when that is LogitBoost)."""


def _fig8_extra_rows(ctx: _Fold, extra, settings: CVSettings):
    """The set's ROIs between the samples that the fold's retrainings learn from: (rows with an
    unsupervised label, their labels, rows with a true label, their labels, corruption order), or None."""
    if extra is None or not settings.fig8_every_frame or extra.X_vision_corrupt is None or len(extra.samples) == 0:
        return None
    es = extra.samples
    uid = es["track_uid"].to_numpy()
    train = np.isin(uid, ctx.res.train_tracks) & es["has_stamp"].to_numpy(dtype=bool)
    ul = (ctx.ul_tracks.reindex(uid).to_numpy(dtype=object) if ctx.ul_tracks is not None
          else np.full(len(uid), None, dtype=object))
    gt = es["gt_label"].to_numpy(dtype=object)
    m_ul, m_tl = train & pd.notna(ul), train & pd.notna(gt)
    return m_ul, ul, m_tl, gt, corruption_order_extra(len(uid), settings.corruption_seed)


def corruption_order_extra(n: int, seed: int) -> np.ndarray:
    """The corruption order of a set's extra ROIs: a permutation of their own (seed + 1), so that
    the samples' order, and with it every test row's corruption, is the same with or without them."""
    from trackstamp.experiments.corruption import corruption_order

    return corruption_order(n, seed + 1)


def _fig8(ctx: _Fold, X_laser: np.ndarray, X_vision: np.ndarray, X_corrupt: np.ndarray, w: np.ndarray, cfg,
          settings: CVSettings, extra=None) -> None:
    """Step 5 of the module docstring (and the diagnostic and fusion-vision-model curves of
    ``FIG8_CURVES``; the latter's training time is ``fig8_vision_model_train_s``); ``extra``: the
    set's ROIs between the samples (``dataset.ExtraRois``), added to the retrainings' rows."""
    from trackstamp.experiments.corruption import corrupted_mask, corruption_order, mix_features
    from trackstamp.learning.fusion import bayesian_average

    res, gt, has_roi, priors = ctx.res, ctx.gt, ctx.has_roi, ctx.priors
    n = len(gt)
    order = corruption_order(n, settings.corruption_seed)
    m_tl, y_tl = ctx.train_sets["TL"]
    m_tl = m_tl & has_roi
    m_ul, ul = ctx.train_sets["UL"]
    m_ul = m_ul & has_roi
    t = time.perf_counter()
    sup = _fit("logitboost", X_vision[m_tl], y_tl[m_tl], cfg, "vision")
    res.timings_s["fig8_supervised_train_s"] = time.perf_counter() - t
    vm = getattr(cfg, "vision_model", "logitboost")
    t = time.perf_counter()
    sup_vm = sup if vm == "logitboost" else _fit(vm, X_vision[m_tl], y_tl[m_tl], cfg, "vision")
    res.timings_s["fig8_vision_model_train_s"] = time.perf_counter() - t
    laser_tl = _fit("svm", X_laser[ctx.train_sets["TL"][0]], y_tl[ctx.train_sets["TL"][0]], cfg)
    laser_ul = _fit("svm", X_laser[ctx.train_sets["UL"][0]], ul[ctx.train_sets["UL"][0]], cfg)
    rows = ctx.test_gen
    pl_ul = _proba(laser_ul, X_laser[rows], priors["UL"])
    pl_tl = _proba(laser_tl, X_laser[rows], priors["TL"])
    ex = _fig8_extra_rows(ctx, extra, settings)
    res.counts["fig8_train_ul"] = int(m_ul.sum()) + (0 if ex is None else int(ex[0].sum()))
    res.counts["fig8_train_ul_extra"] = 0 if ex is None else int(ex[0].sum())
    out: dict[str, list[float]] = {k: [] for k in FIG8_CURVES}
    for share in settings.shares:
        Xmix = mix_features(X_vision, X_corrupt, corrupted_mask(n, share, order))
        if ex is None:
            X_ul, l_ul, X_tl, l_tl = Xmix[m_ul], ul[m_ul], Xmix[m_tl], y_tl[m_tl]
        else:
            em_ul, e_ul, em_tl, e_gt, e_order = ex
            Xe = mix_features(extra.X_vision, extra.X_vision_corrupt, corrupted_mask(len(e_ul), share, e_order))
            X_ul, l_ul = np.vstack([Xmix[m_ul], Xe[em_ul]]), np.concatenate([ul[m_ul], e_ul[em_ul]])
            X_tl, l_tl = np.vstack([Xmix[m_tl], Xe[em_tl]]), np.concatenate([y_tl[m_tl], e_gt[em_tl]])
            del Xe
        t = time.perf_counter()
        est = _fit("logitboost", X_ul, l_ul, cfg, "vision")
        res.timings_s[f"fig8_retrain_{share:.2f}_s"] = time.perf_counter() - t
        # the diagnostic: at share 0 on the samples alone the retrained-on-true-labels model is the supervised one
        est_tl = sup if share == 0.0 and ex is None else _fit("logitboost", X_tl, l_tl, cfg, "vision")
        p_sup = _proba(sup, Xmix[rows], priors["TL"])
        p_self = _proba(est, Xmix[rows], priors["UL"])
        out["supervised"].append(_accuracy(gt[rows], p_sup))
        out["self_supervised"].append(_accuracy(gt[rows], p_self))
        out["combined_supervised"].append(_accuracy(gt[rows], bayesian_average([pl_tl, p_sup], w)))
        out["combined_self_supervised"].append(_accuracy(gt[rows], bayesian_average([pl_ul, p_self], w)))
        out["retrained_true_labels_diagnostic"].append(_accuracy(gt[rows], _proba(est_tl, Xmix[rows], priors["TL"])))
        t = time.perf_counter()
        # another fusion vision model learns from the samples alone: with an SVM (Platt scaling) on every
        # frame, ~2.8x the rows, the reproduce run had not finished its folds after 25 minutes (session 20)
        est_vm = est if vm == "logitboost" else _fit(vm, Xmix[m_ul], ul[m_ul], cfg, "vision")
        del X_ul, X_tl
        res.timings_s["fig8_vision_model_train_s"] += time.perf_counter() - t
        out["supervised_vision_model"].append(_accuracy(gt[rows], _proba(sup_vm, Xmix[rows], priors["TL"])))
        out["self_supervised_vision_model"].append(_accuracy(gt[rows], _proba(est_vm, Xmix[rows], priors["UL"])))
    res.fig8 = out


# -- all folds ---------------------------------------------------------------------------
@dataclass
class CVResult:
    folds: list[FoldResult]
    settings: CVSettings
    fusion_vision_model: str = "logitboost"
    """The vision classifier of the combined figures (``classifier.vision_model``)."""

    def mean_sd(self, key: str, scale: float = 100.0) -> list[float]:
        """[mean, sd] over folds of an accuracy (percent by default; sd with ddof=1 as Matlab's std)."""
        v = np.array([f.accuracy.get(key, np.nan) for f in self.folds], dtype=np.float64)
        v = v[np.isfinite(v)]
        if v.size == 0:
            return [float("nan"), float("nan")]
        return [float(scale * v.mean()), float(scale * v.std(ddof=1)) if v.size > 1 else 0.0]

    def other_fusion_models(self) -> list[str]:
        """The vision classifiers, besides ``fusion_vision_model``, whose fusion the folds also
        scored (accuracies ``combined_UL_with_<name>_vision``, ``combined_general_with_<name>_vision``)."""
        keys = set().union(*(f.accuracy for f in self.folds)) if self.folds else set()
        pre, post = "combined_UL_with_", "_vision"
        return sorted(k[len(pre):-len(post)] for k in keys if k.startswith(pre) and k.endswith(post))

    def confusion(self, key: str) -> np.ndarray:
        """Counts summed over folds (rows true, columns predicted, LABELS order)."""
        return sum((f.confusion[key] for f in self.folds if key in f.confusion),
                   np.zeros((len(LABELS), len(LABELS)), dtype=np.int64))

    def precision_recall(self, key: str) -> dict[str, dict[str, list[float]]]:
        """Per class [mean, sd] (percent) over folds of precision and recall."""
        out: dict[str, dict[str, list[float]]] = {}
        for i, c in enumerate(LABELS):
            prec, rec = [], []
            for f in self.folds:
                cm = f.confusion.get(key)
                if cm is None:
                    continue
                if cm[:, i].sum():
                    prec.append(cm[i, i] / cm[:, i].sum())
                if cm[i, :].sum():
                    rec.append(cm[i, i] / cm[i, :].sum())
            out[c] = {"precision": _ms(prec), "recall": _ms(rec)}
        return out

    def fig8(self, key: str) -> list[list[float]]:
        rows = np.array([f.fig8[key] for f in self.folds if f.fig8], dtype=np.float64)
        if rows.size == 0:
            return []
        return [_ms(rows[:, j]) for j in range(rows.shape[1])]

    def timing(self, key: str) -> list[float]:
        v = [f.timings_s[key] for f in self.folds if key in f.timings_s]
        return _ms(v, scale=1.0)


def _ms(v, scale: float = 100.0) -> list[float]:
    v = np.asarray(v, dtype=np.float64)
    v = v[np.isfinite(v)]
    if v.size == 0:
        return [float("nan"), float("nan")]
    return [float(scale * v.mean()), float(scale * v.std(ddof=1)) if v.size > 1 else 0.0]


def run_cv(ds, *, config, profile=None, settings: CVSettings | None = None,
           labeller: Callable[[pd.DataFrame], np.ndarray] | None = None,
           weights: Sequence[float] | None = None) -> CVResult:
    """The cross-validation over an ``EvalDataset`` (see the module docstring).

    ``labeller(features_df) -> labels`` makes the unsupervised labels of the training fold's
    tracks (default: ``profile_labeller`` with ``profile``); ``weights`` = (laser, vision)
    P(M_k) (default: the profile's fusion weights).
    """
    from joblib import Parallel, delayed

    settings = settings or CVSettings(n_folds=config.evaluation.n_folds, random_state=config.evaluation.random_state)
    if labeller is None:
        # the same call as the pipeline's (pipeline.run.unsupervised_track_labels)
        labeller = partial(profile_labeller, profile=profile, **config.clustering.label_kwargs())
    if weights is None:
        fw = dict(getattr(profile, "fusion_weights", None) or {"laser": 0.5, "vision": 0.5})
        weights = (fw.get("laser", 0.5), fw.get("vision", 0.5))
    s = ds.samples
    track_gt = ds.tracks.set_index("track_uid")["gt_label"]
    strata = s["track_gt_label"].fillna("none").to_numpy()
    groups = fold_groups(s, ds.tracks, getattr(config.evaluation, "fold_groups", "track"))
    folds = track_folds(groups, strata, settings.n_folds, settings.random_state)
    args = (s, ds.X_laser, ds.X_vision, ds.X_vision_corrupt, ds.stamp_features, track_gt, labeller,
            tuple(weights), config.classifier, settings)
    extra = getattr(ds, "extra", None) if settings.fig8_every_frame else None
    if settings.n_jobs == 1:
        results = [run_fold(k, tr, te, *args, extra=extra) for k, (tr, te) in enumerate(folds)]
    else:  # each fold's parts as separate tasks, the longer Fig. 8 parts first
        parts = ("fig8", "tables") if ds.X_vision_corrupt is not None else ("tables",)
        tasks = [(k, p) for p in parts for k in range(len(folds))]
        pieces = Parallel(n_jobs=settings.n_jobs)(delayed(run_fold)(k, *folds[k], *args, parts=(p,),
                                                                    extra=extra if p == "fig8" else None)
                                                  for k, p in tasks)
        results = [merge_parts([r for (k2, _), r in zip(tasks, pieces, strict=True) if k2 == k])
                   for k in range(len(folds))]
    return CVResult(list(results), settings, getattr(config.classifier, "vision_model", "logitboost"))
