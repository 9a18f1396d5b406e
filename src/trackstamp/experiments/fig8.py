"""Fig. 8 (paper §6.2): vision accuracy against the share of corrupted ROIs, supervised vs
self-supervised (the numbers come from ``cv.run_cv``; this module draws them)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from trackstamp.experiments.plotting import finish_figure


def plot_fig8(shares_pct: list[float], curves: dict[str, list[list[float]]], path: Path, title: str = "") -> Path:
    """``curves``: name → [[mean, sd] (percent) per share]; error bars = sd over the folds."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    styles = {"supervised": ("Supervised", "tab:red", "-"), "self_supervised": ("Self-supervised", "tab:blue", "-"),
              "combined_supervised": ("Supervised, combined with laser", "tab:red", ":"),
              "combined_self_supervised": ("Self-supervised, combined with laser", "tab:blue", ":"),
              "retrained_true_labels_diagnostic": ("Diagnostic: retrained on true labels", "tab:green", "--"),
              "supervised_vision_model": ("Supervised, fusion's vision classifier", "tab:orange", "-."),
              "self_supervised_vision_model": ("Self-supervised, fusion's vision classifier", "tab:cyan", "-.")}
    fig, ax = plt.subplots(figsize=(6, 4))
    x = np.asarray(shares_pct, dtype=np.float64)
    for name, ms in curves.items():
        if not ms:
            continue
        a = np.asarray(ms, dtype=np.float64) / 100.0
        label, colour, ls = styles.get(name, (name, None, "-"))
        ax.errorbar(x, a[:, 0], yerr=a[:, 1], label=label, color=colour, ls=ls, marker="o", ms=4, capsize=3)
    ax.axhline(0.9, color="grey", lw=0.8, ls="--")
    ax.set_xlim(-20, 120)
    ax.set_ylim(0.0, 1.0)
    ax.set_xlabel("Corrupted data (in %)")
    ax.set_ylabel("Accuracy")
    ax.legend(fontsize=8, loc="lower left")
    return finish_figure(fig, ax, path, title)
