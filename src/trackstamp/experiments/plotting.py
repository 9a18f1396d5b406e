"""The common ending of every figure: grid, title, tight layout, PNG, close."""

from __future__ import annotations

from pathlib import Path


def finish_figure(fig, ax, path: Path, title: str | None = None, dpi: int = 110) -> Path:
    import matplotlib.pyplot as plt

    ax.grid(alpha=0.3)
    if title:
        ax.set_title(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=dpi)
    plt.close(fig)
    return path
