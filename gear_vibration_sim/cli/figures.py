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


def paper_tvms_figure(healthy, depth_series, angle_series):
    """The paper's Figs. 7 and 8 side by side: TVMS (top) and the cracked tooth's LSR (bottom) of
    the depth series (left) and the angle series (right), each over the healthy curve, with the
    three stages of the cracked tooth's engagement shaded and the deepest case's mean TVMS drop
    written in each (section 3.1: least at the entry, most at the exit).

    Parameters
    ----------
    healthy : MeshStiffness
        The healthy curve.
    depth_series, angle_series : list of (str, MeshStiffness)
        Label and curve of each crack, in the order drawn; the last is annotated.

    Returns
    -------
    matplotlib Figure
    """
    import math

    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 2, sharex=True, figsize=(14, 7.5))
    shades = ("tab:green", "tab:orange", "tab:red")
    for column, (figure, series) in enumerate((("7", depth_series), ("8", angle_series))):
        ax = axes[:, column]
        tooth = series[0][1].crack.tooth
        healthy.plot(ax, label="healthy", tooth=tooth)
        for label, curve in series:
            curve.plot(ax, label=label, tooth=tooth)
        ax[0].get_legend().remove()
        ax[1].legend(loc="upper left", fontsize="small")
        low, high = ax[0].get_ylim()
        ax[0].set_ylim(low, high + 0.35 * (high - low))            # room for the stage labels
        label, deepest = series[-1]
        for number, (stage, shade) in enumerate(zip(deepest.engagement_stages(), shades), start=1):
            for a in ax:
                a.axvspan(math.degrees(stage.start), math.degrees(stage.end), color=shade, alpha=0.1, lw=0)
            ax[0].text(math.degrees(0.5 * (stage.start + stage.end)), 0.98,
                       f"{number}: {stage.name}\n-{stage.drop / 1e6:.1f}e6 N/m\n"
                       f"{-100 * stage.relative_drop:.1f} %",
                       transform=ax[0].get_xaxis_transform(), ha="center", va="top", fontsize="small")
        kind = "crack depths" if column == 0 else "crack angles"
        ax[0].set_title(f"Fig. {figure}a: TVMS, {kind} (stage drops: {label})", fontsize="medium")
        ax[1].set_title(f"Fig. {figure}b: LSR of the cracked tooth", fontsize="medium")
    fig.suptitle("Shaded: the three stages of the cracked tooth's engagement (1 entry and 3 exit in double "
                 "contact, 2 single pair);\nnumbers: the stage's mean TVMS below the healthy curve",
                 fontsize="medium")
    return fig
