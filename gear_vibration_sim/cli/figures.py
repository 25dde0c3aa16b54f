"""``--plot`` for every command: matplotlib checked before any work, figures saved by the command
line only (the result objects draw into axes, ``plot(ax=None)``, and save nothing)."""

from __future__ import annotations

import sys
from pathlib import Path

from gear_vibration_sim.errors import GearSimError

from .output_files import atomic_output


def require_matplotlib() -> None:
    """Fail in one line, saying how to get it, when matplotlib is missing; select the file backend
    (a command line draws no window)."""
    try:
        import matplotlib
    except ImportError:
        raise GearSimError("--plot needs matplotlib, which is not installed: pip install "
                           "'gear_vibration_sim[plot]' (or pip install matplotlib)") from None
    matplotlib.use("Agg")


def save_figure(fig, path: Path, json_output: bool) -> None:
    """Save ``fig`` to ``path`` (whole or not at all), close it and say where it went (on stderr
    when stdout carries JSON)."""
    import matplotlib.pyplot as plt
    fig.tight_layout()
    with atomic_output("--plot", path) as temporary:
        fig.savefig(temporary, dpi=120, format=path.suffix.lstrip(".") or "png")
    plt.close(fig)
    print(f"figure written: {path}", file=sys.stderr if json_output else sys.stdout)
