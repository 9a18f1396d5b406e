"""Bayesian averaging of classifier posteriors (paper §5.3, eq. 10).

    P(Q | f) = Σ_k P(Q | M_k, f) P(M_k | f)

with M_1 the laser SVM and M_2 the vision LogitBoost. As in the paper, P(M_k | f) is a
constant per model, learned beforehand on the small annotated design set "by counting": by
default w_k ∝ the number of design samples that model k classifies correctly (its accuracy
there), normalised to sum to 1. A model that has no output for a sample (no ROI: the segment
is out of the camera's view, or there is no image) is left out of that sample's sum and the
remaining weights are renormalised, so a laser-only sample gets exactly the laser posterior.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from trackstamp.records import LABELS


def _stack(probas: Sequence[np.ndarray | None], n_classes: int | None = None) -> np.ndarray:
    """(K, n, C) with NaN rows where a model has no output (``None`` = none for any row)."""
    shapes = [np.asarray(p).shape for p in probas if p is not None]
    if not shapes:
        raise ValueError("bayesian_average needs at least one model's probabilities")
    n, c = shapes[0]
    if n_classes is not None and c != n_classes:
        raise ValueError(f"expected {n_classes} classes, got {c}")
    out = np.full((len(probas), n, c), np.nan)
    for k, p in enumerate(probas):
        if p is None:
            continue
        a = np.asarray(p, dtype=np.float64)
        if a.shape != (n, c):
            raise ValueError(f"model {k}: probabilities of shape {a.shape}, expected {(n, c)}")
        out[k] = a
    return out


def bayesian_average(probas: Sequence[np.ndarray | None], weights: np.ndarray) -> np.ndarray:
    """(n, C) fused posteriors of eq. (10).

    ``probas``: K arrays (n, C) of model posteriors, or None for a model absent everywhere;
    a row holding any NaN means "model absent for this sample". ``weights`` (K,) ≥ 0 are the
    P(M_k). Each row is Σ_k w_k P_k / Σ_k w_k over the models present in it; a row with no
    model present (or only zero-weight ones) gets the uniform distribution. Rows sum to 1.

    ``weights`` may also be (K, C), one weight per model and class (``learn_model_weights``
    with ``per_class_accuracy``): then P(c | f) ∝ Σ_k w_kc P_k(c | f), renormalised per row.
    """
    P = _stack(probas)
    K, n, c = P.shape
    w = np.asarray(weights, dtype=np.float64)
    if w.ndim == 1:
        if w.shape != (K,):
            raise ValueError(f"weights: expected shape ({K},) or ({K}, {c}), got {w.shape}")
        w = np.repeat(w[:, None], c, axis=1)
    elif w.shape != (K, c):
        raise ValueError(f"weights: expected shape ({K},) or ({K}, {c}), got {w.shape}")
    if np.any(~np.isfinite(w)) or np.any(w < 0):
        raise ValueError("weights must be finite and non-negative")
    present = np.all(np.isfinite(P), axis=2)  # (K, n)
    wk = np.where(present[..., None], w[:, None, :], 0.0)  # (K, n, C)
    num = (wk * np.where(present[..., None], P, 0.0)).sum(axis=0)  # (n, C)
    den = wk.sum(axis=0)  # (n, C): Σ of the weights of the present models
    out = np.full((n, c), 1.0 / c)
    with np.errstate(invalid="ignore", divide="ignore"):
        fused = np.where(den > 0, num / den, 0.0)
    tot = fused.sum(axis=1)
    ok = tot > 0
    out[ok] = fused[ok] / tot[ok, None]
    return out


def _label_indices(y_true: np.ndarray, classes: Sequence[str]) -> np.ndarray:
    y = np.asarray(y_true)
    if y.dtype.kind in "iu":
        return y.astype(np.int64)
    lookup = {c: i for i, c in enumerate(classes)}
    try:
        return np.array([lookup[str(v)] for v in y], dtype=np.int64)
    except KeyError as e:
        raise ValueError(f"unknown label {e.args[0]!r}; expected one of {list(classes)}") from None


def learn_model_weights(probas: Sequence[np.ndarray | None], y_true: np.ndarray, *,
                        method: str = "accuracy", classes: Sequence[str] = LABELS) -> np.ndarray:
    """(K,) model probabilities P(M_k), summing to 1, from a labelled design set.

    ``probas`` as for ``bayesian_average`` (columns in ``classes`` order), ``y_true`` (n,)
    labels (names in ``classes`` or column indices). Only the rows where model k has an output
    count for it.

    - ``accuracy`` (default, the paper's counting): w_k ∝ (correct_k + 1) / (n_k + 2), the
      fraction of its design samples model k classifies correctly (Laplace-smoothed so that
      a model with few samples is not 0 or 1 by chance).
    - ``likelihood``: w_k ∝ exp(mean_i log P_k(y_i | f_i)), the per-sample geometric mean of
      the probability the model gives the true class (a tempered Bayesian evidence).
    - ``per_class_accuracy``: (K, C) weights, w_kc ∝ the smoothed recall of model k on class
      c, normalised over the models for each class ("counting the distribution over the
      classes" read per class).
    """
    P = _stack(probas, n_classes=len(classes))
    y = _label_indices(y_true, classes)
    if y.shape != (P.shape[1],):
        raise ValueError(f"y_true: expected {P.shape[1]} labels, got {y.shape}")
    present = np.all(np.isfinite(P), axis=2)
    if method == "per_class_accuracy":
        C = P.shape[2]
        wc = np.zeros((P.shape[0], C))
        for k in range(P.shape[0]):
            m = present[k]
            pred = np.argmax(P[k, m], axis=1) if np.any(m) else np.zeros(0, dtype=np.int64)
            for c in range(C):
                sel = y[m] == c
                wc[k, c] = (np.sum(pred[sel] == c) + 1.0) / (sel.sum() + 2.0) if np.any(m) else 0.0
        tot = wc.sum(axis=0, keepdims=True)
        if np.any(tot <= 0):
            raise ValueError("no model has any output on the design set")
        return wc / tot
    w = np.zeros(P.shape[0])
    for k in range(P.shape[0]):
        m = present[k]
        if not np.any(m):
            continue
        pk = P[k, m]
        if method == "accuracy":
            correct = float(np.sum(np.argmax(pk, axis=1) == y[m]))
            w[k] = (correct + 1.0) / (m.sum() + 2.0)
        elif method == "likelihood":
            w[k] = np.exp(np.mean(np.log(np.clip(pk[np.arange(pk.shape[0]), y[m]], 1e-12, 1.0))))
        else:
            raise ValueError(f"unknown method {method!r}: accuracy | likelihood | per_class_accuracy")
    if w.sum() <= 0:
        raise ValueError("no model has any output on the design set")
    return w / w.sum()
