"""Multi-class LogitBoost with regression stumps (Friedman, Hastie & Tibshirani 2000, Alg. 6).

Written here because the PyPI ``logitboost`` package no longer works with current
scikit-learn, and scikit-learn's gradient boosting optimises a different (Newton-free
deviance gradient) update. The algorithm, for J classes and N samples:

    F_j(x) = 0, p_j(x) = 1/J
    repeat M times:
        for j = 1..J:
            z_ij = (y*_ij − p_ij) / (p_ij (1 − p_ij)),  clipped to [−max_z, max_z]
            w_ij = p_ij (1 − p_ij)
            f_mj = weighted least-squares regression stump of z_·j on x with weights w_·j
        f_mj ← (J − 1)/J · (f_mj − (1/J) Σ_k f_mk)
        F_j ← F_j + ν f_mj,  p_j = exp(F_j) / Σ_k exp(F_k)

ν (``learning_rate``) is the shrinkage of Friedman, Hastie & Tibshirani (2000, §10; ESL §10.12);
ν = 1 is the paper's plain LogitBoost. On the laser features more rounds, ν < 1 or deeper trees
did not help (session 16, measured in ``learning/classifiers.py``'s docstring): the laser
LogitBoost keeps the paper's 40 plain stumps. Nor did (session 18, fast CV folds, laser UL / TL,
tuning pairs 3201/3202 | 3401/3402, base 97.02 / 97.09 | 96.07 / 96.77): fewer or a few more rounds
(20 / 30 / 50: 97.08 / 97.03, 96.81 / 97.27, 96.84 / 97.24 | 95.80 / 96.32, 95.81 / 96.57, 96.04 /
96.73), ``max_z`` 2 / 3 (96.79 / 97.31, 96.77 / 97.16 | 95.83 / 96.42, 95.96 / 96.94), ``max_bins``
64 / 1024 (96.98 / 97.12, 96.88 / 97.22 | 95.94 / 96.57, 96.04 / 96.91): all within 0.35 of base
(fold sd 0.7-1.6), none up on both pairs in both UL and TL.

The stump search is vectorised over all features and thresholds: each feature is cut once at
up to ``max_bins − 1`` candidate thresholds (the midpoints between sorted distinct values, or
between quantiles when there are more), every sample is coded by its bin in a sparse one-hot
matrix, and one sparse product per iteration gives, for all features, bins and classes at once,
the per-bin sums of w, w·z and counts; cumulative sums over the bins then give the weighted
least-squares gain Sl²/Wl + Sr²/Wr of every split. With at most ``max_bins`` distinct values
per feature the search is exact. The search runs in single precision (it is memory-bound); the
chosen stump's two values are then computed in double precision from the samples. Each side's
sums are accumulated over its own bins (the right side is not total − left: that cancellation
rounded the right weight of valid splits to exactly 0 once samples were fitted, w ~ 1e-12, and the
resulting inf/NaN gains won the argmax and fell back to a constant step, about a third of the
stumps on the vision features of campus 3201/3202).
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from sklearn.base import BaseEstimator, ClassifierMixin
from sklearn.preprocessing import LabelEncoder
from sklearn.utils.multiclass import check_classification_targets
from sklearn.utils.validation import check_is_fitted, validate_data

_W_FLOOR = 1e-12


class LogitBoostClassifier(ClassifierMixin, BaseEstimator):
    """LogitBoost (J-class, Friedman et al. 2000) with regression stumps.

    Parameters
    ----------
    n_estimators : boosting iterations M (the paper: 40).
    max_z : clip of the working response |z| (Friedman et al. recommend 2–4).
    max_bins : candidate thresholds per feature are at most ``max_bins − 1``.
    learning_rate : shrinkage ν of every step, F ← F + ν f_m (1: the paper's LogitBoost).
    random_state : accepted for a uniform factory interface; the fit is deterministic
        (ties between equally good splits go to the lowest feature index).

    Learned: ``classes_``, ``n_features_in_``, ``stump_feature_`` (M, J) int,
    ``stump_threshold_`` (M, J), ``stump_left_`` / ``stump_right_`` (M, J) values for
    x <= threshold / x > threshold (before centring, times ``learning_rate``), ``n_iter_``.
    A stump with threshold inf is a constant step (no feature could be split).
    """

    def __init__(self, n_estimators: int = 40, max_z: float = 4.0, max_bins: int = 256,
                 learning_rate: float = 1.0, random_state: int | None = None) -> None:
        self.n_estimators = n_estimators
        self.max_z = max_z
        self.max_bins = max_bins
        self.learning_rate = learning_rate
        self.random_state = random_state

    # -- fitting -----------------------------------------------------------------------
    def fit(self, X, y):
        X, y = validate_data(self, X, y, dtype=np.float64, ensure_min_samples=2)
        check_classification_targets(y)
        if int(self.n_estimators) < 1:
            raise ValueError(f"n_estimators must be >= 1, got {self.n_estimators}")
        if not (float(self.max_z) > 0):
            raise ValueError(f"max_z must be > 0, got {self.max_z}")
        if int(self.max_bins) < 2:
            raise ValueError(f"max_bins must be >= 2, got {self.max_bins}")
        nu = float(self.learning_rate)
        if not (0 < nu <= 1):
            raise ValueError(f"learning_rate must be in (0, 1], got {self.learning_rate}")
        enc = LabelEncoder().fit(y)
        self.classes_ = enc.classes_
        yi = enc.transform(y)
        n, d = X.shape
        J = len(self.classes_)
        M = int(self.n_estimators)
        self.stump_feature_ = np.zeros((M, J), dtype=np.int64)
        self.stump_threshold_ = np.zeros((M, J))
        self.stump_left_ = np.zeros((M, J))
        self.stump_right_ = np.zeros((M, J))
        self.n_iter_ = 0
        if J == 1:
            return self

        thresholds, bins, n_bins = self._make_bins(X)
        cols = (np.arange(d) * n_bins)[None, :] + bins
        onehot_t = sp.csr_matrix(
            (np.ones(n * d, dtype=np.float32), (cols.ravel(), np.repeat(np.arange(n), d))),
            shape=(d * n_bins, n),
        )
        # A split after bin b is valid when both sides hold samples (fixed over iterations).
        counts = np.bincount(cols.ravel(), minlength=d * n_bins).reshape(d, n_bins).cumsum(axis=1)
        ok = (counts > 0) & (counts < n)
        ok &= np.arange(n_bins)[None, :] < np.array([t.size for t in thresholds])[:, None]
        ok = ok[:, :-1]  # a split after the last bin leaves its right side empty
        thr_table = np.full((d, n_bins), np.inf)
        for f, t in enumerate(thresholds):
            thr_table[f, : t.size] = t

        ystar = np.zeros((n, J))
        ystar[np.arange(n), yi] = 1.0
        F = np.zeros((n, J))
        p = np.full((n, J), 1.0 / J)
        for m in range(M):
            w = np.maximum(p * (1.0 - p), _W_FLOOR)
            z = np.clip((ystar - p) / w, -self.max_z, self.max_z)
            # Split search in single precision (memory-bound); the chosen stump's values are
            # then recomputed exactly in double precision.
            rhs = np.column_stack([w, w * z]).astype(np.float32)
            per_bin = (onehot_t @ rhs).reshape(d, n_bins, 2 * J)
            # Each side is summed over its own bins: the right side as total − left would lose
            # the weights of well-fitted samples (w ~ 1e-12) to float32 round-off and give a side
            # weight of exactly 0 (an inf or NaN gain) next to a valid split.
            # Split after bin b: bins 0..b left, b+1.. right (the last bin is never a split).
            left_sums = np.cumsum(per_bin[:, :-1], axis=1)
            right_sums = np.cumsum(per_bin[:, :0:-1], axis=1)[:, ::-1]
            W_l, S_l = left_sums[..., :J], left_sums[..., J:]
            W_r, S_r = right_sums[..., :J], right_sums[..., J:]
            with np.errstate(divide="ignore", invalid="ignore"):
                gain = S_l * S_l / W_l + S_r * S_r / W_r
            gain[~ok] = -np.inf
            flat = gain.reshape(d * (n_bins - 1), J)
            best = np.argmax(flat, axis=0)  # (J,)
            const = (w * z).sum(axis=0) / w.sum(axis=0)
            fm = np.empty((n, J))
            for j in range(J):
                b = best[j]
                f_idx, b_idx = divmod(int(b), n_bins - 1)
                if not np.isfinite(flat[b, j]):
                    # No feature can be split: the constant weighted mean of z.
                    self.stump_feature_[m, j] = 0
                    self.stump_threshold_[m, j] = np.inf
                    self.stump_left_[m, j] = self.stump_right_[m, j] = nu * const[j]
                    left = np.ones(n, dtype=bool)
                else:
                    self.stump_feature_[m, j] = f_idx
                    self.stump_threshold_[m, j] = thr_table[f_idx, b_idx]
                    left = X[:, f_idx] <= thr_table[f_idx, b_idx]
                    wj, wzj = w[:, j], w[:, j] * z[:, j]
                    self.stump_left_[m, j] = nu * wzj[left].sum() / wj[left].sum()
                    self.stump_right_[m, j] = nu * wzj[~left].sum() / wj[~left].sum()
                fm[:, j] = np.where(left, self.stump_left_[m, j], self.stump_right_[m, j])
            fm = (J - 1.0) / J * (fm - fm.mean(axis=1, keepdims=True))
            F += fm
            p = _softmax(F)
            self.n_iter_ = m + 1
        return self

    def _make_bins(self, X: np.ndarray) -> tuple[list[np.ndarray], np.ndarray, int]:
        """Candidate thresholds per feature, the bin of every sample, and the padded bin count.

        Bin b of feature f holds thr[b − 1] < x <= thr[b]; splitting "x <= thr[b]" puts bins
        0..b on the left.
        """
        n, d = X.shape
        maxb = int(self.max_bins)
        thresholds = []
        for f in range(d):
            u = np.unique(X[:, f])
            if u.size > maxb:
                q = np.quantile(X[:, f], np.linspace(0.0, 1.0, maxb + 1)[1:-1], method="inverted_cdf")
                cand = np.unique(q)
                # Thresholds halfway to the next distinct value keep splits between samples.
                nxt = u[np.minimum(np.searchsorted(u, cand, side="right"), u.size - 1)]
                t = 0.5 * (cand + nxt)
                t = np.unique(t[t < u[-1]])
            else:
                t = 0.5 * (u[:-1] + u[1:])
            thresholds.append(t)
        n_bins = max(2, max(t.size for t in thresholds) + 1)  # >= 1 split column
        bins = np.empty((n, d), dtype=np.int64)
        for f, t in enumerate(thresholds):
            bins[:, f] = np.searchsorted(t, X[:, f], side="left")
        return thresholds, bins, n_bins

    # -- prediction --------------------------------------------------------------------
    def decision_function(self, X) -> np.ndarray:
        """Additive scores: (n, J) F_j(x), centred over the classes; for two classes (n,)
        F_1 − F_0 (positive means ``classes_[1]``), as scikit-learn expects."""
        F = self._scores(X)
        return F[:, 1] - F[:, 0] if F.shape[1] == 2 else F

    def _scores(self, X) -> np.ndarray:
        check_is_fitted(self, "classes_")
        X = validate_data(self, X, dtype=np.float64, reset=False)
        J = len(self.classes_)
        if J == 1 or self.n_iter_ == 0:
            return np.zeros((X.shape[0], J))
        M = self.n_iter_
        feat = self.stump_feature_[:M]
        left = X[:, feat.ravel()] <= self.stump_threshold_[:M].ravel()  # (n, M*J)
        vals = np.where(left, self.stump_left_[:M].ravel(), self.stump_right_[:M].ravel()).reshape(-1, M, J)
        vals = (J - 1.0) / J * (vals - vals.mean(axis=2, keepdims=True))
        return vals.sum(axis=1)

    def predict_proba(self, X) -> np.ndarray:
        """(n, J) class probabilities, columns in ``classes_`` order."""
        return _softmax(self._scores(X))

    def predict(self, X) -> np.ndarray:
        F = self._scores(X)
        return self.classes_[np.argmax(F, axis=1)]

    def __sklearn_tags__(self):
        tags = super().__sklearn_tags__()
        tags.classifier_tags.multi_class = True
        tags.classifier_tags.poor_score = False
        return tags


def _softmax(F: np.ndarray) -> np.ndarray:
    e = np.exp(F - F.max(axis=1, keepdims=True))
    return e / e.sum(axis=1, keepdims=True)
