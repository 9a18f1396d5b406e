"""Classifier benchmarks: our LogitBoost against scikit-learn's stump boosting, and the
paper's Table 4 (training time per whole set, inference time per sample) for SVM, LogitBoost
and LD on laser-sized (16: the paper's 11 and our 5) and vision-sized (940) features.

Data are synthetic (``make_classification``: 3 classes, class-dependent informative
features), generated the same for ours and the peer. The PyPI ``logitboost`` package, the
natural peer, no longer works on current scikit-learn; ``HistGradientBoostingClassifier``
with ``max_depth=1`` and the same 40 iterations (binned stumps, gradient-boosted deviance) is
the closest working library. Times are wall-clock on this machine, best of a few runs.
"""

from __future__ import annotations

import time

import numpy as np
from sklearn.datasets import make_classification
from sklearn.ensemble import HistGradientBoostingClassifier
from threadpoolctl import threadpool_limits

from trackstamp.bench.core import BenchResult, register, timed
from trackstamp.features.laser import N_FEATURES
from trackstamp.learning.classifiers import make_classifier
from trackstamp.learning.fusion import bayesian_average, learn_model_weights
from trackstamp.learning.logitboost import LogitBoostClassifier

# Paper Table 4 (Matlab, 2286 samples): seconds per whole training set / per sample.
PAPER_SVM_LASER_TRAIN_S = 0.44
PAPER_SVM_LASER_INFER_S = 0.02
PAPER_LB_VISION_TRAIN_S = 21.65
PAPER_LB_VISION_INFER_S = 0.41


def _data(n_samples: int, n_features: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    n_inf = min(20, max(2, 2 * n_features // 3))
    X, y = make_classification(n_samples=n_samples, n_features=n_features,
                               n_informative=n_inf, n_redundant=min(20, (n_features - n_inf) // 2),
                               n_classes=3, n_clusters_per_class=2, class_sep=1.0,
                               weights=[0.06, 0.47, 0.47], random_state=seed)
    return X, y


@register("classifiers.logitboost_vs_hgb")
def bench_logitboost_vs_hgb(quick: bool) -> list[BenchResult]:
    n, d = (800, 200) if quick else (3000, 940)
    X, y = _data(n, d, seed=1)
    n_train = int(0.7 * n)
    Xtr, ytr, Xte, yte = X[:n_train], y[:n_train], X[n_train:], y[n_train:]
    with threadpool_limits(1):  # one thread each: CPU time = the cost on an idle core
        c0 = time.process_time()
        t_ours, ours = timed(lambda: LogitBoostClassifier(n_estimators=40).fit(Xtr, ytr), repeat=1)
        c1 = time.process_time()
        t_peer, peer = timed(lambda: HistGradientBoostingClassifier(
            max_depth=1, max_iter=40, early_stopping=False, random_state=0).fit(Xtr, ytr), repeat=1)
        c2 = time.process_time()
    acc_ours = float(ours.score(Xte, yte))
    acc_peer = float(peer.score(Xte, yte))
    peer_name = "sklearn HistGradientBoostingClassifier(max_depth=1, max_iter=40)"
    return [
        BenchResult(f"logitboost train {n_train}x{d}", "train time", "s", t_ours, peer_name, t_peer,
                    target=None, lower_is_better=True),
        BenchResult(f"logitboost train {n_train}x{d}", "train CPU time", "s", c1 - c0, peer_name, c2 - c1,
                    lower_is_better=True),
        BenchResult(f"logitboost test accuracy {n - n_train}x{d}", "accuracy", "fraction", acc_ours, peer_name, acc_peer),
    ]


@register("classifiers.table4")
def bench_table4(quick: bool) -> list[BenchResult]:
    """Table 4 style: train per whole set (3000 samples, the issue's target), infer per sample."""
    n = 800 if quick else 3000
    Xl, yl = _data(n, N_FEATURES, seed=2)
    Xv, yv = _data(n, 200 if quick else 940, seed=3)
    out: list[BenchResult] = []
    paper = "paper Table 4 (Matlab)"
    fitted = {}
    with threadpool_limits(1):
        for modality, X, y in (("laser", Xl, yl), ("vision", Xv, yv)):
            for name in ("svm", "logitboost", "ld"):
                # the vision SVM's γ is 1 / n_features (ClassifierConfig.svm_gamma_vision's default)
                gamma = "auto" if modality == "vision" else 1.0
                t_fit, est = timed(lambda name=name, X=X, y=y, gamma=gamma: make_classifier(
                    name, random_state=0, svm_gamma=gamma).fit(X, y), repeat=1)
                fitted[(modality, name)] = est
                t_inf, _ = timed(lambda est=est, X=X: est.predict_proba(X), repeat=2)
                peer_fit = peer_inf = None
                if (modality, name) == ("laser", "svm"):
                    peer_fit, peer_inf = PAPER_SVM_LASER_TRAIN_S, PAPER_SVM_LASER_INFER_S * 1e3
                if (modality, name) == ("vision", "logitboost"):
                    peer_fit, peer_inf = PAPER_LB_VISION_TRAIN_S, PAPER_LB_VISION_INFER_S * 1e3
                out.append(BenchResult(f"{name} {modality} train ({n}x{X.shape[1]})", "train time per set", "s",
                                       t_fit, paper if peer_fit else None, peer_fit, lower_is_better=True))
                out.append(BenchResult(f"{name} {modality} inference", "time per sample", "ms",
                                       t_inf / n * 1e3, paper if peer_inf else None, peer_inf, lower_is_better=True))
        # The training target: SVM (laser) + LogitBoost (vision) on 3,000 samples.
        c0 = time.process_time()
        t_svm, _ = timed(lambda: make_classifier("svm", random_state=0).fit(Xl, yl), repeat=1)
        t_lb, _ = timed(lambda: make_classifier("logitboost", random_state=0).fit(Xv, yv), repeat=1)
        cpu = time.process_time() - c0
        out.append(BenchResult(f"svm laser + logitboost vision train ({n} samples)", "train time", "s",
                               t_svm + t_lb, paper, PAPER_SVM_LASER_TRAIN_S + PAPER_LB_VISION_TRAIN_S,
                               target=10.0, lower_is_better=True))
        out.append(BenchResult(f"svm laser + logitboost vision train ({n} samples)", "train CPU time", "s",
                               cpu, paper, PAPER_SVM_LASER_TRAIN_S + PAPER_LB_VISION_TRAIN_S,
                               target=10.0, lower_is_better=True))
        # Laser inference + fusion per sample (vision features excluded): target 1 ms.
        svm, lb = fitted[("laser", "svm")], fitted[("vision", "logitboost")]
        pv = lb.predict_proba(Xv)
        w = learn_model_weights([svm.predict_proba(Xl), pv], yl)

        def laser_and_fusion() -> np.ndarray:
            return bayesian_average([svm.predict_proba(Xl), pv], w)

        t_lf, _ = timed(laser_and_fusion, repeat=2)
        out.append(BenchResult("svm laser inference + fusion", "time per sample", "ms", t_lf / n * 1e3,
                               target=1.0, lower_is_better=True))
    return out
