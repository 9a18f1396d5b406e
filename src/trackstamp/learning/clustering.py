"""Clustering of stamp features (paper §4.4): EM, hierarchical, locally scaled spectral, VB-EM.

All methods go through scikit-learn; the one piece written here is the locally scaled affinity
of Zelnik-Manor & Perona (2004), which scikit-learn does not offer: each point gets its own
scale ``sigma_i`` = distance to its K-th nearest neighbour (K = 5 in the paper), and
``A_ij = exp(-d_ij^2 / (sigma_i sigma_j))`` (``A_ii = 0``), fed to ``SpectralClustering`` as a
precomputed affinity.

``cluster(X, method, ...)`` is the uniform entry point; ``cluster_accuracy`` scores clusters
against true labels after matching clusters to classes one-to-one (Hungarian algorithm on the
contingency table), the paper's "number of matches between the cluster index and the true
label".
"""

from __future__ import annotations

import warnings

import numpy as np
from scipy.optimize import linear_sum_assignment
from scipy.spatial.distance import cdist
from scipy.special import log_ndtr
from sklearn.base import BaseEstimator, ClusterMixin
from sklearn.cluster import AgglomerativeClustering, SpectralClustering
from sklearn.exceptions import ConvergenceWarning
from sklearn.mixture import BayesianGaussianMixture, GaussianMixture
from threadpoolctl import threadpool_limits

METHODS: tuple[str, ...] = ("em", "hierarchical", "spectral", "vbgmm")
"""Method names accepted by ``cluster``; the paper's subset search uses the first three."""


def local_scale_affinity(x: np.ndarray, k_neighbors: int = 5) -> np.ndarray:
    """(n, n) Zelnik-Manor & Perona affinity of the rows of ``x`` (n, d).

    ``sigma_i`` is the Euclidean distance from point i to its ``k_neighbors``-th nearest other
    point (clipped to n - 1 when there are fewer points); a zero scale (duplicate points) is
    raised to 1e-9 times the largest scale (or 1) so the affinity stays finite.
    """
    x = np.asarray(x, dtype=np.float64)
    if x.ndim == 1:
        x = x[:, None]
    n = x.shape[0]
    d = cdist(x, x)
    if n < 2:
        return np.zeros((n, n))
    kk = min(int(k_neighbors), n - 1)
    sigma = np.partition(d, kk, axis=1)[:, kk]  # column 0 of the sorted row is the point itself
    floor = 1e-9 * (sigma.max() if sigma.max() > 0 else 1.0)
    sigma = np.maximum(sigma, floor)
    a = np.exp(-(d * d) / np.outer(sigma, sigma))
    np.fill_diagonal(a, 0.0)
    return a


class LocallyScaledSpectralClustering(ClusterMixin, BaseEstimator):
    """Spectral clustering on the locally scaled affinity (Zelnik-Manor & Perona 2004)."""

    def __init__(self, n_clusters: int = 3, k_neighbors: int = 5, random_state: int | None = 0):
        self.n_clusters = n_clusters
        self.k_neighbors = k_neighbors
        self.random_state = random_state

    def fit(self, X, y=None):
        x = np.asarray(X, dtype=np.float64)
        self.affinity_matrix_ = local_scale_affinity(x, self.k_neighbors)
        sc = SpectralClustering(n_clusters=self.n_clusters, affinity="precomputed",
                                random_state=self.random_state)
        with warnings.catch_warnings():
            # with local scales, well separated groups have affinities that underflow to 0
            # between them: a disconnected graph is then the ideal case, not a failure
            warnings.filterwarnings("ignore", message="Graph is not fully connected",
                                    category=UserWarning)
            # sklearn retries with LOBPCG by itself when ARPACK fails: a slower, correct path
            warnings.filterwarnings("ignore", message="ARPACK has failed",
                                    category=RuntimeWarning)
            # ... and LOBPCG, on tied points, may stop just short of its tolerance: its
            # embedding is still the one k-means clusters (sklearn uses it all the same)
            warnings.filterwarnings("ignore", message="Exited (at iteration|postprocessing)",
                                    category=UserWarning)
            # k-means on the embedding of tied points may find fewer distinct centres
            warnings.filterwarnings("ignore", category=ConvergenceWarning)
            self.labels_ = sc.fit_predict(self.affinity_matrix_)
        return self


def cluster(X: np.ndarray, method: str, n_clusters: int = 3, random_state: int = 0, *,
            n_init: int = 3, spectral_k: int = 5, max_components: int = 8) -> np.ndarray:
    """(n,) int cluster labels of the rows of ``X`` (n, d) by ``method`` (see ``METHODS``).

    * ``em``: GaussianMixture, full covariances, ``n_init`` k-means and ``n_init`` random
      initialisations, best likelihood kept (``fit_em``).
    * ``hierarchical``: agglomerative clustering, Ward linkage.
    * ``spectral``: ``LocallyScaledSpectralClustering`` with K = ``spectral_k``.
    * ``vbgmm``: BayesianGaussianMixture (Dirichlet process prior, up to ``max_components``,
      full covariances); the number of clusters it keeps is its estimate of the number of
      classes (``n_clusters`` is ignored), see ``estimate_n_classes``.

    Runs with one BLAS thread: on small problems BLAS threads only add contention.
    """
    with threadpool_limits(1):
        return cluster_unlimited(X, method, n_clusters, random_state, n_init=n_init,
                                 spectral_k=spectral_k, max_components=max_components)


def cluster_unlimited(X: np.ndarray, method: str, n_clusters: int = 3, random_state: int = 0, *,
                      n_init: int = 3, spectral_k: int = 5, max_components: int = 8
                      ) -> np.ndarray:
    """``cluster`` without its single-BLAS-thread guard (for callers that set it once)."""
    x = np.asarray(X, dtype=np.float64)
    if x.ndim == 1:
        x = x[:, None]
    if x.shape[0] < n_clusters:
        raise ValueError(f"cluster: {x.shape[0]} points cannot make {n_clusters} clusters")
    if not np.all(np.isfinite(x)):
        raise ValueError("cluster: features must be finite")
    if method == "em":
        return fit_em(x, n_clusters, random_state, n_init=n_init).predict(x)
    if method == "hierarchical":
        return AgglomerativeClustering(n_clusters=n_clusters, linkage="ward").fit_predict(x)
    if method == "spectral":
        return LocallyScaledSpectralClustering(n_clusters, spectral_k, random_state).fit(x).labels_
    if method == "vbgmm":
        return _vbgmm(x, max_components, n_init, random_state).predict(x)
    raise ValueError(f"unknown clustering method {method!r}; choose from {METHODS}")


def fit_em(x: np.ndarray, n_components: int = 3, random_state: int = 0, *, n_init: int = 3
           ) -> GaussianMixture:
    """EM for a full-covariance Gaussian mixture from several starts: ``n_init`` k-means and
    ``n_init`` random-data initialisations; the fit with the best likelihood bound is kept
    (k-means starts alone split elongated clusters across their long axis).

    Features with few distinct values (cell counts of small stamps) make k-means starts find
    fewer distinct clusters than asked, and some starts stop at ``max_iter``; both are normal
    here (the best start is kept), so those sklearn ConvergenceWarnings are silenced.
    """
    best = None
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", category=ConvergenceWarning)
        for init in ("kmeans", "random_from_data"):
            gm = GaussianMixture(n_components=n_components, covariance_type="full",
                                 n_init=n_init, init_params=init, reg_covar=1e-4, max_iter=200,
                                 random_state=random_state).fit(x)
            if best is None or gm.lower_bound_ > best.lower_bound_:
                best = gm
    return best


def fit_em_from(x: np.ndarray, means: np.ndarray, covariances: np.ndarray, weights: np.ndarray, *,
                reg_covar: float = 1e-4, max_iter: int = 200) -> GaussianMixture:
    """Plain maximum-likelihood EM (full covariances) from ONE given start: component c starts
    at ``means[c]`` (C, d), ``covariances[c]`` (C, d, d) and weight ``weights[c]`` (C,).

    Used for EM started from the design set's class Gaussians (``subset_search``'s "em_design"):
    the start is the only thing the design set gives; every parameter is then re-estimated from
    ``x`` (n, d) alone, so component c ends where the data's likelihood takes it (usually, not
    necessarily, still on class c). ``reg_covar`` is added to the start's covariances too, so a
    degenerate design class (tied cell counts) still gives an invertible start. Starts that stop
    at ``max_iter`` are kept (their ConvergenceWarning is silenced, as in ``fit_em``)."""
    x = np.asarray(x, dtype=np.float64)
    mu = np.asarray(means, dtype=np.float64)
    cov = np.asarray(covariances, dtype=np.float64)
    c, d = mu.shape
    if cov.shape != (c, d, d) or x.ndim != 2 or x.shape[1] != d:
        raise ValueError(f"fit_em_from: {c} starts of {d} features need ({c}, {d}, {d}) covariances and (n, {d}) data")
    w = np.clip(np.asarray(weights, dtype=np.float64).reshape(c), 1e-3, None)
    cov = 0.5 * (cov + np.swapaxes(cov, 1, 2)) + reg_covar * np.eye(d)
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", category=ConvergenceWarning)
        return GaussianMixture(n_components=c, covariance_type="full", means_init=mu, weights_init=w / w.sum(),
                               precisions_init=np.linalg.inv(cov), reg_covar=reg_covar, max_iter=max_iter,
                               random_state=0).fit(x)


def _vbgmm(x: np.ndarray, max_components: int, n_init: int, random_state: int
           ) -> BayesianGaussianMixture:
    bg = BayesianGaussianMixture(
        n_components=min(max_components, x.shape[0]), covariance_type="full",
        weight_concentration_prior_type="dirichlet_process", weight_concentration_prior=0.01,
        n_init=n_init, max_iter=500, reg_covar=1e-4, random_state=random_state)
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", category=ConvergenceWarning)
        return bg.fit(x)


def estimate_n_classes(X: np.ndarray, max_components: int = 8, random_state: int = 0,
                       n_init: int = 3, min_weight: float | None = None) -> int:
    """Number of classes found by the variational Bayesian mixture (the paper's future work):
    components whose weight exceeds ``min_weight`` (default ``1 / (2 * max_components)``) and
    that own at least one point."""
    x = np.asarray(X, dtype=np.float64)
    if x.ndim == 1:
        x = x[:, None]
    with threadpool_limits(1):
        bg = _vbgmm(x, max_components, n_init, random_state)
    thr = 1.0 / (2 * max_components) if min_weight is None else min_weight
    owned = np.bincount(bg.predict(x), minlength=bg.n_components) > 0
    return int(np.sum((bg.weights_ > thr) & owned))


def match_clusters(true_labels, cluster_labels) -> dict:
    """One-to-one map cluster id -> class maximising agreements (Hungarian algorithm).

    Clusters left without a class (more clusters than classes) are absent from the map."""
    t = np.asarray(true_labels)
    c = np.asarray(cluster_labels)
    classes, ti = np.unique(t, return_inverse=True)
    clusters, ci = np.unique(c, return_inverse=True)
    table = np.zeros((clusters.size, classes.size), dtype=np.int64)
    np.add.at(table, (ci, ti), 1)
    rows, cols = linear_sum_assignment(-table)
    return {_py(clusters[r]): _py(classes[k]) for r, k in zip(rows, cols, strict=True)}


def _py(v):
    """A numpy scalar as the plain Python value (str, int, ...)."""
    return v.item() if isinstance(v, np.generic) else v


def cluster_accuracy(true_labels, cluster_labels) -> float:
    """Fraction of points whose cluster is matched (one-to-one, Hungarian) to their class."""
    t = np.asarray(true_labels)
    c = np.asarray(cluster_labels)
    if t.shape != c.shape or t.size == 0:
        raise ValueError("cluster_accuracy needs two label arrays of the same non-zero length")
    classes, ti = np.unique(t, return_inverse=True)
    _, ci = np.unique(c, return_inverse=True)
    table = np.zeros((ci.max() + 1, classes.size), dtype=np.int64)
    np.add.at(table, (ci, ti), 1)
    rows, cols = linear_sum_assignment(-table)
    hits = int(table[rows, cols].sum())
    return hits / t.size


class AnchoredGaussianMixture(BaseEstimator):
    """EM for a full-covariance Gaussian mixture whose components are anchored to known classes.

    Maximum a posteriori EM: component c has a Normal-inverse-Wishart prior centred on
    ``means_prior[c]`` (C, d) and ``covariances_prior[c]`` (C, d, d), worth
    ``prior_strength`` tracks (tau); the mixing weights start at ``weights_prior`` (C,) and get
    a Dirichlet prior worth ``weight_prior_strength`` tracks. With responsibilities r_ic, the
    M-step is, with N_c = sum_i r_ic, xbar_c the weighted mean and S_c the weighted scatter:

    * mu_c = (N_c xbar_c + tau mu0_c) / (N_c + tau)
    * Sigma_c = (S_c + tau Sigma0_c + N_c tau / (N_c + tau) (xbar_c - mu0_c)(xbar_c - mu0_c)^T)
      / (N_c + tau) + reg_covar I
    * w_c = (N_c + tau_w w0_c) / (N + tau_w)

    tau = 0 is plain EM started at the prior (which, on held-out logs, often spends a component
    on splitting a frequent class and loses a rare one); tau -> inf keeps the prior's classes.
    Component c keeps standing for the class of its prior, so no naming step is needed.
    Written here because scikit-learn's mixtures take one prior shared by all components.

    ``covariates`` (column indices) are conditioning variables, not evidence: with x = (f, v),
    f the features and v the covariates, the responsibilities use the conditional density
    p(f | v, c) = N((f, v); mu_c, Sigma_c) / N(v; mu_c[v], Sigma_c[v, v]) instead of the joint,
    so each class's features are modelled as a linear function of the covariates (how extents
    shrink with range) while the covariates' own distribution never votes for a class. The
    M-step is unchanged: the joint Gaussian's estimates also give the conditional's.

    ``hidden`` (``fit`` and ``predict_proba``; (n, d) bool, True: that row does not show that
    column) marks features a track cannot show (``learning.unsupervised.label_tracks``: a far
    end-on bike has no length along its motion). The E-step then uses the row's marginal density
    over its shown columns (conditional on the covariates, which are always shown), and such a row
    counts in the mixing weights but not in the M-step's means and covariances: the class
    Gaussians are learned from the rows that show every feature, and a row that shows fewer is only
    classified by them. No hidden cell: the plain MAP EM above, bit for bit. Measured on the tuning
    pairs campus 3201/3202 / 3401/3402 (fold labels, rules of ``hidden_cells`` at 2.5 returns, cos
    0.9, 0.1 m, 1 s; on 3401/3402 also the camera-ROI samples on wrongly labelled tracks, each track
    weighted by its share of the 4 folds that label it, of 2997; no rule: 96.58 %, 64): this M-step
    96.21 / 97.37 %, 46 samples; the missing-data EM's M-step (hidden cells completed by each
    component's conditional mean, its conditional covariance added to the scatter) 96.21 / 97.02 %,
    64 samples (far end-on cars completed into the car class widen it to walkers' widths: an impure
    walker track at 6.6 m/s with 15 ROI samples became car); the plain M-step on the hidden values as if
    shown 95.90 / 97.06 %, 52 samples.

    ``censored`` (``fit`` and ``predict_proba``; (n, d) bool, session 16) marks cells whose value is
    a lower bound: the object is at least that large (an extent of a track whose segments' edges are
    occluded, ``stamps.features.occluded_edges``). The E-step then uses the row's density over its
    shown columns times, for each censored column j, P(x_j' >= x_j | shown columns) under the
    component's conditional Gaussian (the product over censored columns, their correlation given
    the shown ones ignored); such a row, like a hiding one, leaves the M-step's means and
    covariances. A cell both hidden and censored is hidden. No censored cell: as without
    ``censored``, bit for bit. Measured in ``learning/unsupervised.py`` (module doc, session 16).
    """

    def __init__(self, means_prior, covariances_prior, weights_prior=None, prior_strength: float = 100.0,
                 weight_prior_strength: float = 0.0, max_iter: int = 200, tol: float = 1e-6,
                 reg_covar: float = 1e-4, covariates: tuple[int, ...] = ()):
        self.means_prior = means_prior
        self.covariances_prior = covariances_prior
        self.weights_prior = weights_prior
        self.prior_strength = prior_strength
        self.weight_prior_strength = weight_prior_strength
        self.max_iter = max_iter
        self.tol = tol
        self.reg_covar = reg_covar
        self.covariates = covariates

    def _priors(self, d: int):
        mu0 = np.asarray(self.means_prior, dtype=np.float64)
        cov0 = np.asarray(self.covariances_prior, dtype=np.float64)
        c = mu0.shape[0]
        if mu0.shape != (c, d) or cov0.shape != (c, d, d):
            raise ValueError(f"AnchoredGaussianMixture: priors must be ({c}, {d}) means and "
                             f"({c}, {d}, {d}) covariances for {d} features")
        w0 = (np.full(c, 1.0 / c) if self.weights_prior is None
              else np.asarray(self.weights_prior, dtype=np.float64).reshape(c))
        if np.any(w0 <= 0) or not np.all(np.isfinite(w0)):
            raise ValueError("AnchoredGaussianMixture: prior weights must be positive")
        if not self.prior_strength >= 0 or not self.weight_prior_strength >= 0:
            raise ValueError("AnchoredGaussianMixture: prior strengths must be >= 0")
        return mu0, cov0 + self.reg_covar * np.eye(d), w0 / w0.sum()

    def _hidden_patterns(self, hidden, shape: tuple[int, int], censored=None
                         ) -> list[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]]:
        """[(rows, shown columns, hidden columns, censored columns)] per pattern of hidden and
        censored columns that hides or censors any (class doc); [] without either. Raises ValueError
        for a bad mask (wrong shape, a hidden or censored covariate, or every feature of a row hidden)."""
        if hidden is None and censored is None:
            return []
        n, d = shape
        cv = [int(j) for j in self.covariates]
        feat = np.setdiff1d(np.arange(d), cv)
        masks = []
        for name, m in (("hidden", hidden), ("censored", censored)):
            m = np.zeros((n, d), dtype=bool) if m is None else np.asarray(m, dtype=bool)
            if m.shape != (n, d):
                raise ValueError(f"AnchoredGaussianMixture: {name} must be ({n}, {d}) bool, got {m.shape}")
            if m[:, cv].any():
                raise ValueError(f"AnchoredGaussianMixture: {name} may not mark a covariate")
            masks.append(m)
        h, c = masks
        if feat.size and h[:, feat].all(axis=1).any():
            raise ValueError("AnchoredGaussianMixture: hidden may not hide a covariate or all of a row's features")
        c = c & ~h
        if not c.any():
            if not h.any():
                return []
            pats, inv = np.unique(h, axis=0, return_inverse=True)
            inv = inv.reshape(-1)
            return [(np.flatnonzero(inv == i), np.flatnonzero(~p), np.flatnonzero(p), _NO_COLUMNS)
                    for i, p in enumerate(pats) if p.any()]
        code = h.astype(np.int8) + 2 * c.astype(np.int8)  # 0 shown, 1 hidden, 2 censored
        pats, inv = np.unique(code, axis=0, return_inverse=True)
        inv = inv.reshape(-1)
        return [(np.flatnonzero(inv == i), np.flatnonzero(p == 0), np.flatnonzero(p == 1), np.flatnonzero(p == 2))
                for i, p in enumerate(pats) if p.any()]

    def _log_joint(self, x: np.ndarray, patterns=()) -> np.ndarray:
        """(n, C) log w_c + log N(x_i; mu_c, Sigma_c), less log N(v_i; mu_c[v], Sigma_c[v, v])
        over the ``covariates`` v when there are any; over the shown columns only for the rows
        of ``patterns`` (``_hidden_patterns``; class doc), with the censored columns' log
        survival given the shown ones added."""
        n, d = x.shape
        cv = [int(j) for j in self.covariates]
        if any(not 0 <= j < d for j in cv) or len(set(cv)) != len(cv) or len(cv) >= d:
            raise ValueError(f"AnchoredGaussianMixture: covariates {cv} must be distinct columns of "
                             f"the {d} and leave at least one feature")
        out = np.empty((n, self.means_.shape[0]))
        for c in range(self.means_.shape[0]):
            mean, cov = self.means_[c], self.covariances_[c]
            out[:, c] = np.log(self.weights_[c]) + _log_normal(x, mean, cov)
            if cv:
                out[:, c] -= _log_normal(x[:, cv], mean[cv], cov[np.ix_(cv, cv)])
            for rows, vis, _, cen in patterns:
                xr = x[np.ix_(rows, vis)]
                out[rows, c] = np.log(self.weights_[c]) + (_log_normal(xr, mean[vis], cov[np.ix_(vis, vis)])
                                                           if vis.size else 0.0)
                if cv:
                    out[rows, c] -= _log_normal(x[np.ix_(rows, cv)], mean[cv], cov[np.ix_(cv, cv)])
                if cen.size:
                    out[rows, c] += _log_survival(x[np.ix_(rows, cen)], xr, mean, cov, vis, cen)
        return out

    def fit(self, X, y=None, hidden=None, censored=None):
        """MAP EM on the rows of ``X`` (n, d); ``hidden`` (n, d) bool: cells the rows do not show,
        ``censored`` (n, d) bool: cells that are lower bounds (class doc; None: none)."""
        x = np.asarray(X, dtype=np.float64)
        if x.ndim != 2 or x.shape[0] < 1 or not np.all(np.isfinite(x)):
            raise ValueError("AnchoredGaussianMixture: X must be a non-empty finite (n, d) array")
        mu0, cov0, w0 = self._priors(x.shape[1])
        pats = self._hidden_patterns(hidden, x.shape, censored)
        tau, tau_w = float(self.prior_strength), float(self.weight_prior_strength)
        self.means_, self.covariances_, self.weights_ = mu0.copy(), cov0.copy(), w0.copy()
        eye = np.eye(x.shape[1])
        prev = -np.inf
        self.converged_ = False
        for it in range(1, self.max_iter + 1):
            lj = self._log_joint(x, pats)
            norm = np.logaddexp.reduce(lj, axis=1)
            r = np.exp(lj - norm[:, None])
            bound = float(norm.mean())
            self.n_iter_ = it
            if abs(bound - prev) < self.tol:
                self.converged_ = True
                break
            prev = bound
            n_all = r.sum(axis=0)
            if pats:  # rows hiding a cell leave the Gaussians' M-step (class doc)
                r = r.copy()
                for rows, *_ in pats:
                    r[rows] = 0.0
            nk = r.sum(axis=0) if pats else n_all
            xbar = (r.T @ x) / np.maximum(nk, 1e-12)[:, None]
            for c in range(mu0.shape[0]):
                dx = x - xbar[c]
                scatter = (r[:, c:c + 1] * dx).T @ dx
                dm = (xbar[c] - mu0[c])[:, None]
                denom = nk[c] + tau
                if denom <= 1e-12:  # no point and no prior: keep the start
                    continue
                self.means_[c] = (nk[c] * xbar[c] + tau * mu0[c]) / denom
                self.covariances_[c] = ((scatter + tau * cov0[c] + (nk[c] * tau / denom) * (dm @ dm.T))
                                        / denom + self.reg_covar * eye)
            w = (n_all + tau_w * w0) / (n_all.sum() + tau_w)
            self.weights_ = np.maximum(w, 1e-12) / np.maximum(w, 1e-12).sum()
        self.lower_bound_ = prev if not self.converged_ else bound
        return self

    def predict_proba(self, X, hidden=None, censored=None) -> np.ndarray:
        """(n, C) responsibilities; ``hidden`` and ``censored`` as in ``fit``."""
        x = np.asarray(X, dtype=np.float64)
        lj = self._log_joint(x, self._hidden_patterns(hidden, x.shape, censored))
        return np.exp(lj - np.logaddexp.reduce(lj, axis=1)[:, None])

    def predict(self, X, hidden=None, censored=None) -> np.ndarray:
        return np.argmax(self.predict_proba(X, hidden, censored), axis=1)


_NO_COLUMNS = np.zeros(0, dtype=np.int64)


def _log_survival(xc: np.ndarray, xv: np.ndarray, mean: np.ndarray, cov: np.ndarray, vis: np.ndarray,
                  cen: np.ndarray) -> np.ndarray:
    """(n,) sum over the censored columns ``cen`` of log P(X_j >= xc[:, j] | X_vis = xv) under
    N(mean, cov): each column's conditional Gaussian given the shown columns ``vis`` (its marginal
    when none is shown); ``xc`` (n, |cen|), ``xv`` (n, |vis|)."""
    out = np.zeros(xc.shape[0])
    for k, j in enumerate(cen.tolist()):
        if vis.size:
            s_vj = cov[vis, j]
            w = np.linalg.solve(cov[np.ix_(vis, vis)], s_vj)
            mu = mean[j] + (xv - mean[vis]) @ w
            var = float(cov[j, j] - s_vj @ w)
        else:
            mu, var = np.full(xc.shape[0], mean[j]), float(cov[j, j])
        out += log_ndtr((mu - xc[:, k]) / np.sqrt(max(var, 1e-12)))
    return out


def _log_normal(x: np.ndarray, mean: np.ndarray, cov: np.ndarray) -> np.ndarray:
    """(n,) log N(x_i; mean, cov) of the rows of ``x`` (n, d)."""
    chol = np.linalg.cholesky(cov)
    y = np.linalg.solve(chol, (x - mean).T)
    return -0.5 * (y * y).sum(axis=0) - np.log(np.diag(chol)).sum() - 0.5 * x.shape[1] * np.log(2 * np.pi)


def class_gaussians(z: np.ndarray, labels, classes, reg: float = 1e-3
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(means (C, d), covariances (C, d, d), shares (C,)) of the rows of ``z`` (n, d) per class
    of ``classes`` (labels equal to the class name); the priors of
    ``AnchoredGaussianMixture``. A covariance gets ``reg`` on its diagonal; a class with fewer
    than 2 rows gets the covariance of all rows (the identity if there are fewer than 2)."""
    x = np.asarray(z, dtype=np.float64)
    y = np.asarray(labels, dtype=object)
    d = x.shape[1]
    pooled = np.cov(x.T).reshape(d, d) if x.shape[0] >= 2 else np.eye(d)
    means, covs, shares = [], [], []
    for c in classes:
        m = y == c
        if not m.any():
            raise ValueError(f"class_gaussians: no row of class {c!r}")
        means.append(x[m].mean(axis=0))
        covs.append((np.cov(x[m].T).reshape(d, d) if m.sum() >= 2 else pooled) + reg * np.eye(d))
        shares.append(m.mean())
    return np.array(means), np.array(covs), np.array(shares)
