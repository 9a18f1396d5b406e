"""The paper's supervised classifiers (§5.2), built by name, and their storage without pickle.

- ``svm``: C-SVC, C = 1, RBF kernel exp(−γ|u − v|²) with γ = 1, on scaled features (below),
  with multi-class probabilities by pairwise coupling (Wu, Lin & Weng 2004, method 2) of
  Platt-scaled one-against-one decision values, as LIBSVM does. Written out here
  (``PairwiseCoupledSVC``) because scikit-learn 1.9 deprecated ``SVC(probability=True)`` and
  its replacement (``CalibratedClassifierCV``) calibrates one-vs-rest, not pairwise.
- ``ld``: linear discriminant (``LinearDiscriminantAnalysis``) on standardised features; on the
  laser features (``ld_transform = "symlog"``, the laser default of ``classifier_from_config``)
  each feature is first log-compressed (``SymLogTransformer``), see below.

The SVM's feature scaling (``svm_scaling``). γ = 1 only means something for a given scale of
the features; the paper used LIBSVM, whose guide scales every feature linearly to [−1, 1]
(``svm-scale``). ``minmax`` does exactly that; ``symlog_minmax`` (default, ours) first
compresses heavy tails (``SymLogMinMaxScaler``: the laser features' number of points,
covariances, cross-section and fit errors span 3–4 orders of magnitude, so a linear scaling
puts most samples in a corner); ``standard`` (z-scores) is the previous behaviour. Measured
on the held-out campus sets (laser SVM, 5-fold by track, UL / TL): seeds 3001+3002
standard 83.7 / 90.6, minmax 88.6 / 92.5, symlog_minmax 90.5 / 93.8; seeds 3101+3102
84.1 / 85.8, 81.7 / 86.2, 85.6 / 88.4.
- ``logitboost``: ``LogitBoostClassifier`` (40 regression-stump iterations).

The laser SVM's C = 1, γ = 1 and scaling, re-measured (session 14) on the shipped labeller's
unsupervised labels (5-fold CV by track, persistent samples, laser SVM UL / TL, tuning pairs
campus 3201/3202 | 3401/3402; base 97.13 / 97.17 | 94.68 / 94.60): the (C, γ) surface is flat
around (1, 1) and nothing beat it on both pairs. C 0.3 / 3 / 10: 97.11 / 97.12 / 96.62 UL on
3201/3202, 94.51 / 94.55 / 94.42 on 3401/3402; γ 0.3 / 3: 97.11 / 96.86, 94.43 / 93.64; (3, 0.3)
97.16, 94.16; (10, 0.3) 97.01, 94.45. (C, γ) chosen per training fold by an inner 3-fold CV by
track on the fold's own UL labels (grid C 0.3–30 × γ 0.3–3, no true labels): 96.94 / 94.49 UL
(TL, chosen on true labels: 97.28 / 94.84); it picks C 3–10, γ 0.3, i.e. it fits the UL labels'
errors more closely. ``class_weight="balanced"`` 97.25 / 94.25 UL (TL 96.96 / 93.49);
``minmax`` scaling 96.60 / 93.80; the symlog scale's percentile 25 / 50 / 95 (75 kept):
96.80 / 97.02 / 97.01, 94.49 / 94.79 / 94.41. Label cleaning before the fit (tracks whose
inner-CV votes mostly disagree with their UL label dropped / relabelled): 96.97 / 94.38,
96.51 / 93.70. On the tuning pairs the UL and TL SVMs are equally accurate (UL wrong & TL right
0.6 / 0.8 % of the test samples, the reverse 0.5 / 0.9 %); their common error is far bikes of
1–3 returns seen end-on called pedestrian (16 / 24 % of the bike samples UL, 12 / 20 % TL). On
3101/3102 (UL 94.45, TL 95.11) the gap is mostly one car (log 3101, object 141) split into 16
tracks, three of them seen end-on at 10–30 m (1–3 returns, 0.15–0.5 m wide, ~4 m/s) and
labelled pedestrian: the UL SVM calls 30 samples of its other tracks pedestrian (car ->
pedestrian 3.1 % UL, 1.8 % TL): the SVM follows its wrong labels.

The laser LD's log compression (session 16, issue 7: laser LD TL was 91.3 % on 3101/3102
against the paper's 92.04). LD assumes Gaussian classes with one shared covariance; the laser
features are positive and skewed over 2-4 orders of magnitude (n_points 1-300, range 2-60 m,
fit errors and extents 0-2 m), so a class's cloud is far from Gaussian and the raw-feature LD
called 54 / 47 % of the bike samples pedestrian on the tuning pairs (TL). ``SymLogTransformer``
maps each feature to sign(x) ln(1 + |x| / s_j), s_j the 5th percentile of its nonzero |x| (so
each feature is close to a plain log above its smallest values; LD is affine invariant, so only
s_j matters). Measured (5-fold CV by track, persistent samples, laser LD UL / TL, tuning pairs
campus 3201/3202 | 3401/3402): raw 90.55 / 91.52 | 88.57 / 90.72 -> 94.07 / 94.60 | 91.87 / 92.40.
Other transforms measured, all within ~0.5 of it: s_j the 10 / 25 / 50th percentile 94.10 / 94.54,
94.17 / 94.33, 93.60 / 94.40 | 91.43 / 92.22, 91.22 / 92.31, 91.17 / 92.23; one s for every
feature (0.001 / 0.01 / 0.1) 93.34 / 93.61, 93.75 / 93.75, 94.44 / 94.48 | 90.71 / 91.44,
91.70 / 92.33, 92.37 / 92.50; the SVM's ``SymLogMinMaxScaler`` (75th percentile of |x| with
zeros) 92.99 / 94.05 | 90.42 / 91.84; Yeo-Johnson (``PowerTransformer``) 94.21 / 94.66 |
92.18 / 92.50; normal quantile transform 94.16 / 94.02 | 91.39 / 91.85. The vision LD keeps
plain z-scores (its figures are above the paper's; the change is the laser's only). Checked once
on the second held-out pair 3101/3102: laser LD UL 90.95 -> 93.32 (paper 82.41), TL 91.34 ->
93.01 (paper 92.04); every other Table 2, 3, 7 and 8 figure bit for bit the same.

Laser LogitBoost and SVM on true labels (session 16, issue 7): on these features they are at
the ceiling of what the 16 columns carry, not held back by their settings. Same CV, laser
LogitBoost TL / UL on 3201/3202 | 3401/3402, base (40 plain stumps) 97.18 / 96.66 | 95.38 /
94.57: 80 / 160 rounds 97.07 / 96.65, 96.94 / 96.51 | 95.12 / 94.76, 94.67 / 94.54; ν 0.5 at 80
/ 160 rounds 97.15 / 96.83, 97.11 / 96.76 | 94.91 / 94.47, 95.02 / 94.63; depth-2 / 3 trees
instead of stumps (40 rounds, ν 1 / 0.5) 96.75 / 96.93, 97.41 / 97.04 | 95.16 / 94.46, 95.06 /
94.80; and as a ceiling, scikit-learn's HistGradientBoosting (200 depth-3 trees) 97.66 / 97.12 |
95.54 / 94.90, a 300-tree random forest 97.32 / 97.09 | 95.21 / 94.79. Laser SVM TL / UL, base
97.17 / 97.21 | 94.63 / 94.75: the 5th / 50th-percentile symlog + [-1, 1] 96.92 / 97.19, 97.05 /
97.13 | 94.61 / 94.52, 94.68 / 94.82; a uniform quantile transform 97.09 / 97.16 | 94.82 /
94.81; symlog + robust (median / IQR) scaling at γ 0.3 97.07 / 97.29 | 94.64 / 94.62; without
max_speed or max_n_points all within ±0.3. Where the TL errors are (LogitBoost; SVM alike):
bikes called pedestrian are 39 / 47 % of them (3201/3202 | 3401/3402); 23 of 37 / 48 of 69 bike
errors are bikes seen end-on (heading within 30° of the line of sight) with 1-3 returns, whose
cross-section at scan height (the rider's two legs beside a 0.1 m frame) is a walker's two legs,
and bikes going under 2 m/s (the simulator's walkers reach 1.9) are 67 / 52 % wrong (12 of 18 /
38 of 73 samples). What would separate them is speed, and the tracker's is noisy: on pure tracks
of walkers (true speed <= 1.9 m/s) the running ``max_speed`` exceeds 2.5 m/s at 22 / 16 % of the
samples, the per-scan speed is off by more than 0.7 m/s at 10 %. With the *true* speed as a 17th
column LogitBoost TL reaches 98.59 | 96.84, with the true running max 98.40 | 98.08 (SVM 98.36 |
96.62): a steadier speed estimate (the front end's, e.g. from the centroids' displacement over
a second) is where the laser TL figures would gain, not the classifiers. On 3101/3102 (after
the one check, diagnosis only) laser LogitBoost TL is 95.28 (paper 97.37): of its 136 wrong
samples 57 are cars, 31 of them cars seen end-on as 1-3 returns (a corner beside an occluder:
3101's object 141 alone gives 21, 0.13-0.23 m wide at 8-32 m), 19 are bikes under 2 m/s (19 of
30 such samples wrong), 27 other bikes, 33 walkers; its walkers' running ``max_speed`` exceeds
2.5 m/s at 19 % of their samples.

The laser ``max_speed`` for LogitBoost (session 18, issue 7: laser LogitBoost TL 97.35 on 3101/3102
against the paper's 97.37), nothing kept (here, not in ``features/laser.py``, so that the stream's
source hash stays).
The tracker's speed at a track's first observation is always 0 (the new filter), so the held max
is 0 for every track's first 0.5 s (99.7 % of the tracks' first samples; none after 0.5 s); 37 of
the 80 laser LogitBoost TL errors on 3201/3202 are such first samples (12.5 % of them wrong, 1.4 %
after 1 s). Measured offline (the front end's per-observation speeds dumped once per log; the held
max rebuilt from them equals column 10 bit for bit on all four logs), the same folds and labels as
the fast CV, laser LogitBoost UL / TL then SVM UL / TL, tuning pairs 3201/3202 | 3401/3402, base
97.02 / 97.09, 97.74 / 97.58 | 96.07 / 96.77, 96.16 / 96.13 (fold sd 0.4-1.9):

* the birth's 0 left out of the held max: 96.94 / 97.23, 97.37 / 97.47 | 95.53 / 96.16, 95.93 /
  95.93 (the 0 is a "young track" flag the classifiers use);
* before the track is 0.5 s old, the running max / the current speed instead of the held max:
  96.92 / 97.41, 97.65 / 97.57 | 95.86 / 96.41, 96.12 / 95.83; 96.84 / 97.06, 97.58 / 97.64 | 96.19 /
  96.55, 96.20 / 95.94;
* the window of the last 0.5 s or the last N observations, whichever holds more (a far track's
  sparse observations): N = 7 / 10 / 13 / 19: LogitBoost TL 97.25 / 97.46 / 97.09 / 97.39 | 96.80 /
  97.01 / 96.64 / 96.71, SVM TL within 0.16 of base: no plateau (N = 10's +0.37 / +0.24 sits between
  7's +0.16 / +0.03 and 13's 0.00 / -0.13), noise; the last 19 observations alone equal N = 19;
* an 18th column, LogitBoost only: n_points·range 97.02 / 97.05 | 96.12 / 96.79; max_n_points·
  range 97.06 / 97.24 | 95.94 / 96.94; max_speed·max_across_extent 96.88 / 97.12 | 96.25 / 96.44.

Models are stored with skops (``save_model`` / ``load_model``): loading accepts only the
types in ``TRUSTED_TYPES``; anything else, a broken file or another format version raises
``InputError`` (a tampered or foreign model folder is refused, not executed).
"""

from __future__ import annotations

import json
import logging
import zipfile
from itertools import combinations
from pathlib import Path

import numpy as np
from scipy.optimize import minimize
from sklearn.base import BaseEstimator, ClassifierMixin, TransformerMixin
from sklearn.discriminant_analysis import LinearDiscriminantAnalysis
from sklearn.model_selection import StratifiedKFold
from sklearn.pipeline import Pipeline, make_pipeline
from sklearn.preprocessing import LabelEncoder, StandardScaler
from sklearn.svm import SVC
from sklearn.utils.multiclass import check_classification_targets
from sklearn.utils.validation import check_is_fitted, validate_data

from trackstamp.errors import InputError
from trackstamp.learning.logitboost import LogitBoostClassifier

log = logging.getLogger(__name__)

CLASSIFIER_NAMES: tuple[str, ...] = ("svm", "ld", "logitboost")
SVM_SCALINGS: tuple[str, ...] = ("symlog_minmax", "minmax", "standard")
LD_TRANSFORMS: tuple[str, ...] = ("symlog", "standard")
MODEL_FORMAT_VERSION = 1


class PairwiseCoupledSVC(ClassifierMixin, BaseEstimator):
    """C-SVC (RBF) with LIBSVM-style multi-class probabilities.

    For every pair of classes (i, j) a sigmoid P(i | {i, j}, f) = 1 / (1 + exp(A f + B)) is
    fitted (Platt 2000, with Lin, Lin & Weng's targets) to the one-against-one decision values
    f of held-out samples of a ``n_folds`` cross-validation; at prediction the pairwise
    probabilities r_ij are coupled by Wu, Lin & Weng's method 2: minimise
    Σ_i Σ_{j≠i} (r_ji p_i − r_ij p_j)² subject to Σ p = 1, a (J+1)-square linear system per
    sample. The classification itself (``predict``) is the SVC's one-against-one vote.

    The ``n_folds`` held-out fits all draw their kernel values from one RBF Gram matrix of the
    training set, computed once with BLAS (``K = exp(−γ‖u − v‖²)``, LIBSVM's
    ``kernel="precomputed"``), when there are at most ``gram_max_samples`` samples (its memory
    is 8 n² bytes) and γ is a number or ``auto``; otherwise (and always for the final fit) each
    fit evaluates its own kernel as before. Same SVMs up to
    rounding; the gain is on wide features: LIBSVM evaluates the RBF kernel without BLAS, so
    on the 940 vision features the five held-out fits were ~5/6 of the training time.
    """

    def __init__(self, C: float = 1.0, gamma: float | str = 1.0, n_folds: int = 5,
                 random_state: int | None = None, gram_max_samples: int = 4000) -> None:
        self.C = C
        self.gamma = gamma
        self.n_folds = n_folds
        self.random_state = random_state
        self.gram_max_samples = gram_max_samples

    def _svc(self) -> SVC:
        return SVC(C=self.C, kernel="rbf", gamma=self.gamma, decision_function_shape="ovo")

    def _gamma_value(self, X: np.ndarray) -> float:
        """γ as SVC resolves it (``auto``: 1 / n_features; a number as it is)."""
        return 1.0 / X.shape[1] if self.gamma == "auto" else float(self.gamma)

    def _gram(self, X: np.ndarray) -> np.ndarray:
        """(n, n) RBF kernel matrix of ``X``."""
        sq = np.einsum("ij,ij->i", X, X)
        d2 = sq[:, None] + sq[None, :] - 2.0 * (X @ X.T)
        np.maximum(d2, 0.0, out=d2)
        d2 *= -self._gamma_value(X)
        return np.exp(d2, out=d2)

    def _heldout_fit_decision(self, X: np.ndarray, yi: np.ndarray, tr: np.ndarray, te: np.ndarray,
                              gram: np.ndarray | None) -> np.ndarray:
        if gram is None:
            return self._svc().fit(X[tr], yi[tr]).decision_function(X[te])
        svc = SVC(C=self.C, kernel="precomputed", decision_function_shape="ovo").fit(gram[np.ix_(tr, tr)], yi[tr])
        return svc.decision_function(gram[np.ix_(te, tr)])

    def fit(self, X, y):
        X, y = validate_data(self, X, y, dtype=np.float64, ensure_min_samples=2)
        check_classification_targets(y)
        enc = LabelEncoder().fit(y)
        self.classes_ = enc.classes_
        yi = enc.transform(y)
        J = len(self.classes_)
        if J < 2:
            raise ValueError("PairwiseCoupledSVC needs at least 2 classes in the training data; got 1 class")
        self.svc_ = self._svc().fit(X, yi)
        pairs = list(combinations(range(J), 2))
        # Held-out one-against-one decision values for the sigmoid fits.
        dec = np.full((X.shape[0], len(pairs)), np.nan)
        counts = np.bincount(yi, minlength=J)
        k = int(min(self.n_folds, counts.min()))
        if k >= 2:
            folds = StratifiedKFold(k, shuffle=True, random_state=self.random_state)
            # γ = "scale" depends on each fold's variance: those fits evaluate their own kernel
            gram = self._gram(X) if X.shape[0] <= self.gram_max_samples and self.gamma != "scale" else None
            for tr, te in folds.split(X, yi):
                if len(np.unique(yi[tr])) < J:
                    continue
                dec[te] = self._heldout_fit_decision(X, yi, tr, te, gram).reshape(len(te), -1)
            del gram
        missing = np.isnan(dec).any(axis=1)
        if missing.any():  # too few samples for CV: fall back on the training decision values
            dec[missing] = self.svc_.decision_function(X[missing]).reshape(int(missing.sum()), -1)
        self.sigmoid_ab_ = np.zeros((len(pairs), 2))
        for q, (i, j) in enumerate(pairs):
            sel = (yi == i) | (yi == j)
            self.sigmoid_ab_[q] = _platt(dec[sel, q], yi[sel] == i)
        return self

    def ovo_decision(self, X) -> np.ndarray:
        """(n, J(J−1)/2) one-against-one decision values (positive: the pair's first class)."""
        check_is_fitted(self, "svc_")
        X = validate_data(self, X, dtype=np.float64, reset=False)
        d = self.svc_.decision_function(X)
        return d.reshape(X.shape[0], -1)

    def predict_proba(self, X) -> np.ndarray:
        """(n, J) class probabilities by pairwise coupling, columns in ``classes_`` order."""
        d = self.ovo_decision(X)
        J = len(self.classes_)
        r_first = 1.0 / (1.0 + np.exp(np.clip(self.sigmoid_ab_[:, 0] * d + self.sigmoid_ab_[:, 1], -500, 500)))
        r_first = np.clip(r_first, 1e-7, 1 - 1e-7)
        return couple_pairwise(r_first, J)

    def predict(self, X) -> np.ndarray:
        check_is_fitted(self, "svc_")
        X = validate_data(self, X, dtype=np.float64, reset=False)
        return self.classes_[self.svc_.predict(X)]


def couple_pairwise(r_first: np.ndarray, n_classes: int) -> np.ndarray:
    """Wu, Lin & Weng (2004) method 2: (n, J) probabilities from (n, J(J−1)/2) pairwise
    r_ij = P(i | i or j), pairs in ``itertools.combinations`` order."""
    n = r_first.shape[0]
    J = n_classes
    r = np.zeros((n, J, J))
    for q, (i, j) in enumerate(combinations(range(J), 2)):
        r[:, i, j] = r_first[:, q]
        r[:, j, i] = 1.0 - r_first[:, q]
    rt = np.swapaxes(r, 1, 2)  # rt[:, i, j] = r_ji
    Q = -rt * r  # Q_ij = −r_ji r_ij for i ≠ j
    diag = (rt**2).sum(axis=2)  # Q_ii = Σ_{j≠i} r_ji²  (r_ii = 0)
    Q[:, np.arange(J), np.arange(J)] = diag
    A = np.zeros((n, J + 1, J + 1))
    A[:, :J, :J] = Q
    A[:, :J, J] = 1.0
    A[:, J, :J] = 1.0
    b = np.zeros((n, J + 1))
    b[:, J] = 1.0
    p = np.linalg.solve(A, b[..., None])[:, :J, 0]
    p = np.clip(p, 0.0, None)
    return p / p.sum(axis=1, keepdims=True)


def _platt(f: np.ndarray, positive: np.ndarray) -> np.ndarray:
    """(A, B) of P(positive | f) = 1 / (1 + exp(A f + B)), with Platt's smoothed targets."""
    n_pos = float(positive.sum())
    n_neg = float(positive.size - n_pos)
    t = np.where(positive, (n_pos + 1.0) / (n_pos + 2.0), 1.0 / (n_neg + 2.0))

    def nll(ab: np.ndarray) -> tuple[float, np.ndarray]:
        a = ab[0] * f + ab[1]
        # −[t log p + (1 − t) log(1 − p)] with p = 1/(1 + e^a), written stably.
        loss = np.logaddexp(0.0, a) - (1.0 - t) * a
        g = 1.0 / (1.0 + np.exp(-a)) - (1.0 - t)  # d loss / d a
        return float(loss.sum()), np.array([np.dot(g, f), g.sum()])

    b0 = np.log((n_neg + 1.0) / (n_pos + 1.0))
    res = minimize(nll, np.array([0.0, b0]), jac=True, method="L-BFGS-B")
    return res.x


class SymLogMinMaxScaler(TransformerMixin, BaseEstimator):
    """Per feature j, fitted on the training data: z_j = sign(x_j) · ln(1 + |x_j| / s_j), with
    s_j the ``quantile``-th percentile of |x_j| (its maximum when that is 0, 1 when the
    feature is all 0), then z_j mapped linearly to [−1, 1] by its training min and max
    (LIBSVM's ``svm-scale``; a constant feature maps to 0). With ``log=False`` only the
    linear [−1, 1] step (``svm-scale`` itself). Test values outside the training range go
    beyond ±1, as with ``svm-scale``. Monotone per feature, so it changes distances only."""

    def __init__(self, quantile: float = 75.0, log: bool = True) -> None:
        self.quantile = quantile
        self.log = log

    def _compress(self, X: np.ndarray) -> np.ndarray:
        return np.sign(X) * np.log1p(np.abs(X) / self.scale_) if self.log else X

    def fit(self, X, y=None):
        X = validate_data(self, X, dtype=np.float64)
        a = np.abs(X)
        s = np.percentile(a, self.quantile, axis=0)
        mx = a.max(axis=0)
        self.scale_ = np.where(s > 0, s, np.where(mx > 0, mx, 1.0))
        z = self._compress(X)
        self.min_, self.max_ = z.min(axis=0), z.max(axis=0)
        return self

    def transform(self, X):
        check_is_fitted(self, "scale_")
        X = validate_data(self, X, dtype=np.float64, reset=False)
        span = self.max_ - self.min_
        z = self._compress(X)
        return np.where(span > 0, 2.0 * (z - self.min_) / np.where(span > 0, span, 1.0) - 1.0, 0.0)


class SymLogTransformer(TransformerMixin, BaseEstimator):
    """Per feature j, fitted on the training data: z_j = sign(x_j) · ln(1 + |x_j| / s_j), with s_j
    the ``quantile``-th percentile of the feature's nonzero |x_j| (1 when it is all 0). Near a
    plain log above the feature's smallest values, linear below them, 0 stays 0; monotone per
    feature. The laser LD's compression of skewed positive features (module docstring)."""

    def __init__(self, quantile: float = 5.0) -> None:
        self.quantile = quantile

    def fit(self, X, y=None):
        X = validate_data(self, X, dtype=np.float64)
        if not (0.0 <= float(self.quantile) <= 100.0):
            raise ValueError(f"quantile must be in [0, 100], got {self.quantile}")
        a = np.abs(X)
        nz = np.where(a > 0, a, np.nan)
        has = (a > 0).any(axis=0)
        s = np.ones(X.shape[1])
        if has.any():
            s[has] = np.nanpercentile(nz[:, has], float(self.quantile), axis=0)
        self.scale_ = s
        return self

    def transform(self, X):
        check_is_fitted(self, "scale_")
        X = validate_data(self, X, dtype=np.float64, reset=False)
        return np.sign(X) * np.log1p(np.abs(X) / self.scale_)


def svm_scaler(kind: str):
    """The SVM's feature scaling by name (see the module docstring)."""
    if kind == "symlog_minmax":
        return SymLogMinMaxScaler()
    if kind == "minmax":
        return SymLogMinMaxScaler(log=False)
    if kind == "standard":
        return StandardScaler()
    raise ValueError(f"unknown svm scaling {kind!r}; choose one of {', '.join(SVM_SCALINGS)}")


def make_classifier(name: str, random_state: int | None = 0, *, svm_c: float = 1.0,
                    svm_gamma: float | str = 1.0, svm_scaling: str = "symlog_minmax", logitboost_iterations: int = 40,
                    logitboost_max_z: float = 4.0, logitboost_learning_rate: float = 1.0,
                    ld_transform: str = "standard"):
    """A fresh, unfitted estimator by name: ``svm`` | ``ld`` | ``logitboost`` (see module doc).
    ``ld_transform``: ``standard`` (z-scores only) or ``symlog`` (``SymLogTransformer`` first)."""
    if name == "svm":
        return Pipeline([("scale", svm_scaler(svm_scaling)),
                         ("svm", PairwiseCoupledSVC(C=svm_c, gamma=svm_gamma, random_state=random_state))])
    if name == "ld":
        if ld_transform not in LD_TRANSFORMS:
            raise ValueError(f"unknown ld transform {ld_transform!r}; choose one of {', '.join(LD_TRANSFORMS)}")
        steps = [SymLogTransformer()] if ld_transform == "symlog" else []
        return make_pipeline(*steps, StandardScaler(), LinearDiscriminantAnalysis())
    if name == "logitboost":
        return LogitBoostClassifier(n_estimators=logitboost_iterations, max_z=logitboost_max_z,
                                    learning_rate=logitboost_learning_rate, random_state=random_state)
    raise ValueError(f"unknown classifier {name!r}; choose one of {', '.join(CLASSIFIER_NAMES)}")


def classifier_from_config(name: str, cfg, sensor: str = "laser") -> object:
    """``make_classifier`` with the parameters of a ``ClassifierConfig`` section.

    ``sensor`` (``laser`` | ``vision``) picks the SVM's γ: ``svm_gamma`` (the paper's 1) for
    the 16 laser features; ``svm_gamma_vision`` for the 940 vision features, whose default
    (None) is 1 / n_features, LIBSVM's own default (``SVC(gamma="auto")``). With γ = 1 on 940
    scaled features the squared distance even between nearest neighbours is > 100, every
    kernel value is < 1e-40 (exactly 0 for z-scores, below exp(−745)) and the SVM predicts
    the majority class only: measured 72.0 / 72.1 % (UL / TL) on seeds 3001+3002, the share
    of cars. It also picks LogitBoost's shrinkage: ``logitboost_learning_rate_vision`` on the
    vision features, 1 (the paper's) on the laser ones; and the LD's transform:
    ``ld_transform_laser`` on the laser features, z-scores only on the vision ones."""
    if sensor not in ("laser", "vision"):
        raise ValueError(f"sensor must be laser or vision, got {sensor!r}")
    gamma = cfg.svm_gamma
    if sensor == "vision":
        gv = getattr(cfg, "svm_gamma_vision", None)
        gamma = "auto" if gv is None else gv
    lr = getattr(cfg, "logitboost_learning_rate_vision", 1.0) if sensor == "vision" else 1.0
    iters = getattr(cfg, "logitboost_iterations_vision", None) if sensor == "vision" else None
    return make_classifier(name, cfg.random_state, svm_c=cfg.svm_c, svm_gamma=gamma,
                           svm_scaling=getattr(cfg, "svm_scaling", "symlog_minmax"),
                           logitboost_iterations=cfg.logitboost_iterations if iters is None else iters,
                           logitboost_max_z=cfg.logitboost_max_z,
                           logitboost_learning_rate=lr,
                           ld_transform=getattr(cfg, "ld_transform_laser", "standard") if sensor == "laser"
                           else "standard")


# -- persistence ---------------------------------------------------------------------------
TRUSTED_TYPES: tuple[str, ...] = (
    "trackstamp.learning.classifiers.PairwiseCoupledSVC",
    "trackstamp.learning.classifiers.SymLogMinMaxScaler",
    "trackstamp.learning.classifiers.SymLogTransformer",
    "trackstamp.learning.logitboost.LogitBoostClassifier",
    "trackstamp.features.vision.VisionFeatures",
    "sklearn.pipeline.Pipeline",
    "sklearn.preprocessing._data.StandardScaler",
    "sklearn.svm._classes.SVC",
    "sklearn.discriminant_analysis.LinearDiscriminantAnalysis",
    "sklearn.preprocessing._label.LabelEncoder",
    "numpy.dtype",
    "numpy.ndarray",
    "numpy.float64",
    "numpy.int64",
    "numpy.int32",
    "builtins.slice",
)
"""Every type a stored model may contain; ``load_model`` refuses files with any other."""


def save_model(est, path: Path | str) -> Path:
    """Write a fitted estimator to ``path`` (a ``.skops`` zip) and its ``.json`` sidecar."""
    import skops.io as sio

    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    sio.dump(est, p)
    meta = {"format_version": MODEL_FORMAT_VERSION, "type": f"{type(est).__module__}.{type(est).__qualname__}"}
    p.with_suffix(".json").write_text(json.dumps(meta, indent=1))
    return p


def load_model(path: Path | str):
    """Read a model written by ``save_model``. Raises InputError when the file is missing,
    broken, of another format version, or holds types outside ``TRUSTED_TYPES``."""
    import skops.io as sio

    p = Path(path)
    if not p.is_file():
        raise InputError("model file not found", path=str(p))
    meta_path = p.with_suffix(".json")
    try:
        meta = json.loads(meta_path.read_text())
    except (OSError, ValueError):
        raise InputError("model metadata missing or unreadable", path=str(meta_path)) from None
    if not isinstance(meta, dict) or meta.get("format_version") != MODEL_FORMAT_VERSION:
        raise InputError(f"model format version {meta.get('format_version') if isinstance(meta, dict) else '?'}"
                         f" is not {MODEL_FORMAT_VERSION}; retrain", path=str(p))
    try:
        untrusted = sio.get_untrusted_types(file=p)
    except (zipfile.BadZipFile, OSError, ValueError, KeyError) as e:
        raise InputError(f"not a readable model file ({type(e).__name__})", path=str(p)) from None
    unknown = sorted(set(untrusted) - set(TRUSTED_TYPES))
    if unknown:
        raise InputError(f"model holds untrusted types {', '.join(unknown)}; refused", path=str(p))
    try:
        return sio.load(p, trusted=list(untrusted))
    except Exception as e:  # noqa: BLE001 - a corrupt payload can fail in many ways
        raise InputError(f"model file is corrupt ({type(e).__name__}: {e})", path=str(p)) from None
