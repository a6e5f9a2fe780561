"""Uncertainty figures: the reliability diagram, the sparsification curve, a pose with per-joint uncertainty.

Like :mod:`drpose.vis.poses`: matplotlib's Agg canvas without pyplot, files written atomically.
"""

from __future__ import annotations

from itertools import cycle
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from drpose.geometry.skeleton import BONES
from drpose.vis.poses import save_figure, to_plot_frame


def _np(x: Any) -> np.ndarray:
    return np.asarray(x.detach().cpu() if hasattr(x, "detach") else x, dtype=np.float64)


def _figure(inches=(4.2, 4.0)) -> tuple[Figure, Any]:
    fig = Figure(figsize=inches, layout="constrained")
    FigureCanvasAgg(fig)
    return fig, fig.add_subplot(1, 1, 1)


def plot_reliability(levels: Any, observed_raw: Any, observed: Any, ece_raw: float, ece: float,
                     path: str | Path | None = None, title: str = "") -> Figure:
    """Observed share of joints inside the p-ball against the confidence level p, raw and calibrated."""
    fig, ax = _figure()
    p = _np(levels)
    ax.plot([0, 1], [0, 1], color="gray", linestyle=":", linewidth=1, label="ideal")
    ax.plot(p, _np(observed_raw), color="tab:red", label=f"raw spread (ECE {ece_raw:.3f})")
    ax.plot(p, _np(observed), color="tab:blue", label=f"calibrated (ECE {ece:.3f})")
    ax.set(xlim=(0, 1), ylim=(0, 1), xlabel="expected share p (confidence level)",
           ylabel="observed share of joints with error inside", title=title or "reliability")
    ax.set_aspect("equal")
    ax.legend(fontsize=7, loc="upper left")
    ax.grid(alpha=0.3)
    if path is not None:
        save_figure(fig, path)
    return fig


def plot_sparsification(fraction: Any, curve: Any, oracle: Any, ause: float, path: str | Path | None = None,
                        baselines: dict[str, Any] | None = None, title: str = "") -> Figure:
    """Mean error (mm) of the joints kept after discarding the most uncertain fraction, with the oracle's."""
    fig, ax = _figure((4.8, 3.6))
    x = _np(fraction)
    ax.plot(x, _np(curve), color="tab:blue", label=f"by the calibrated uncertainty (AUSE {ause:.1f} mm)")
    colours = cycle(("tab:orange", "tab:green", "tab:purple", "tab:brown"))
    for name, values in (baselines or {}).items():
        ax.plot(x, _np(values), linestyle="--", linewidth=1, color=next(colours), label=f"by {name}")
    ax.plot(x, _np(oracle), color="black", label="oracle (by true error)")
    ax.set(xlim=(0, 1), ylim=(0, None), xlabel="fraction of joints discarded (most uncertain first)",
           ylabel="mean error of the rest (mm)", title=title or "sparsification")
    ax.legend(fontsize=7)
    ax.grid(alpha=0.3)
    if path is not None:
        save_figure(fig, path)
    return fig


def plot_pose_uncertainty(pose: Any, uncertainty: Any, path: str | Path | None = None, title: str = "") -> Figure:
    """A pose (17, 3) in mm, its joints drawn with area and colour by the uncertainty (17,) in mm."""
    pts = to_plot_frame(_np(pose))  # (17, 3)
    unc = _np(uncertainty)
    if pts.shape != (len(unc), 3):
        raise ValueError(f"plot_pose_uncertainty: pose must be (J, 3) and uncertainty (J,), got {pts.shape} and {unc.shape}")
    fig = Figure(figsize=(4.4, 4.0))
    FigureCanvasAgg(fig)
    ax = fig.add_subplot(1, 1, 1, projection="3d")
    for child, parent in BONES:
        seg = pts[[child, parent]]
        ax.plot(seg[:, 0], seg[:, 1], seg[:, 2], color="dimgray", linewidth=1.5)
    top = max(float(unc.max()), 1e-6)
    dots = ax.scatter(pts[:, 0], pts[:, 1], pts[:, 2], s=10 + 190 * unc / top, c=unc, cmap="viridis",
                      vmin=0, vmax=top, depthshade=False)
    fig.colorbar(dots, ax=ax, shrink=0.6, label="uncertainty sigma (mm)")
    centre = (pts.max(0) + pts.min(0)) / 2
    half = float((pts.max(0) - pts.min(0)).max()) / 2 * 1.1 + 1e-6
    ax.set(xlim=(centre[0] - half, centre[0] + half), ylim=(centre[1] - half, centre[1] + half),
           zlim=(centre[2] - half, centre[2] + half))
    ax.set_box_aspect((1, 1, 1))
    ax.view_init(elev=12, azim=-70)
    ax.tick_params(labelsize=6)
    ax.set_title(title or "per-joint uncertainty", fontsize=9)
    if path is not None:
        save_figure(fig, path)
    return fig
