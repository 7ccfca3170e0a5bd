"""Figures as PNG files: matplotlib on a file-only backend, imported only when a plot is drawn.

Matplotlib is the optional ``plot`` extra: :func:`pyplot` gives None without it, and every
experiment then writes its CSV and JSON alone.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from ..files.atomic import atomic_path


def pyplot() -> Any:
    """matplotlib.pyplot with a file-only backend, or None when matplotlib is absent."""
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        return None
    return plt


def save_png(fig: Any, path: Path, dpi: int = 110) -> Path:
    """Save a matplotlib figure as PNG through a temporary file and a rename, and close it."""
    import matplotlib.pyplot as plt

    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=dpi, format="png")
    plt.close(fig)
    return path
