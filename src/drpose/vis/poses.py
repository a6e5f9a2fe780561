"""Figures: 3D poses in the style of the DRPose paper's Figure 5, H/K sweep plots, pose animations.

Never opens a window: figures live on matplotlib's Agg canvas without pyplot, so pyplot's global state and
backend stay untouched. Poses are camera-frame Human3.6M-17 (x right, y down, z forward;
docs/method.md#human36m-data) and are drawn upright: z as depth, -y as up. Files are written atomically
(temp file, then rename).
"""

from __future__ import annotations

import csv
import importlib.util
import math
from collections import defaultdict
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.animation import FuncAnimation, PillowWriter
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from mpl_toolkits.mplot3d import Axes3D  # noqa: F401  (registers the "3d" projection)

from drpose.geometry.skeleton import BONES, LEFT, NUM_JOINTS, RIGHT
from drpose.io import atomic_write_path

SIDE_COLOURS = {"left": "tab:blue", "right": "tab:red", "centre": "dimgray"}
PANEL_INCHES = 3.2
MAIN_STYLE = {"linewidth": 2.2, "alpha": 1.0}
HYPOTHESIS_STYLE = {"linewidth": 0.8, "alpha": 0.25}  # thin and translucent, drawn under the refined pose
SAMPLE_KEYS = ("initial", "refined", "hypotheses", "ground_truth", "title")


def bone_side(child: int) -> str:
    """'left', 'right' or 'centre' for the bone ending at joint ``child``."""
    return "left" if child in LEFT else "right" if child in RIGHT else "centre"


def to_plot_frame(points: np.ndarray) -> np.ndarray:
    """Camera frame (..., 3) to plot axes (x, depth z, up -y) (..., 3): camera y points down."""
    return np.stack([points[..., 0], points[..., 2], -points[..., 1]], axis=-1)


def save_figure(fig: Figure, path: str | Path, dpi: int = 100) -> Path:
    """Write ``fig`` (format from the suffix) atomically."""
    return atomic_write_path(path, lambda tmp: fig.savefig(tmp, dpi=dpi))


def plot_poses_3d(
    initial: Any,
    refined: Any = None,
    hypotheses: Any = None,
    ground_truth: Any = None,
    title: str | None = None,
    path: str | Path | None = None,
) -> Figure:
    """One pose side by side per kind: initial, refined (over its thin hypotheses), ground truth.

    Poses (17, 3), hypotheses (H, 17, 3), numpy or torch. All panels share one cube of axis limits.
    """
    sample = _sample_arrays(
        {"initial": initial, "refined": refined, "hypotheses": hypotheses, "ground_truth": ground_truth},
        "plot_poses_3d",
    )
    panels = _panels(sample)
    fig = _new_figure(1, len(panels))
    _draw_row(fig, 0, 1, panels)
    if title:
        fig.suptitle(title)
    if path is not None:
        save_figure(fig, path)
    return fig


def plot_error_vs_hk(summary_csv: str | Path, metric: str = "j_agg/mpjpe", path: str | Path | None = None) -> Figure:
    """Error against the number of hypotheses H, one line per number of DDIM steps K.

    Reads a sweep summary CSV with columns ``sampler.H`` / ``sampler.K`` (else ``H`` / ``K``) and ``metric``;
    rows repeating an (H, K) pair (e.g. seeds) are averaged.
    """
    summary_csv = Path(summary_csv)
    if not summary_csv.is_file():
        raise FileNotFoundError(f"sweep summary not found: {summary_csv}")
    with summary_csv.open(newline="") as f:
        reader = csv.DictReader(f)
        table = list(reader)
        columns = list(reader.fieldnames or [])
    h_col, k_col = (_pick_column(summary_csv, columns, name) for name in ("H", "K"))
    if metric not in columns:
        raise KeyError(f"{summary_csv}: no metric column '{metric}'; columns are {columns}")
    values: dict[int, dict[int, list[float]]] = defaultdict(lambda: defaultdict(list))
    for line, row in enumerate(table, start=2):  # line 1 is the header
        h, k = (_integer(summary_csv, line, c, row[c]) for c in (h_col, k_col))
        values[k][h].append(_number(summary_csv, line, metric, row[metric]))
    if not values:
        raise ValueError(f"{summary_csv}: no rows")
    fig = Figure(figsize=(5.0, 3.6), layout="constrained")
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    for k in sorted(values):
        hs = sorted(values[k])
        ax.plot(hs, [float(np.mean(values[k][h])) for h in hs], marker="o", label=f"K = {k}")
    ax.set_xticks(sorted({h for per_k in values.values() for h in per_k}))
    ax.set_xlabel("H (hypotheses)")
    ax.set_ylabel(metric)
    ax.grid(alpha=0.3)
    ax.legend()
    if path is not None:
        save_figure(fig, path)
    return fig


def animate_poses(poses: Any, path: str | Path, fps: float = 25.0, title: str | None = None) -> Path:
    """A GIF of a pose sequence (T, 17, 3), written with matplotlib's PillowWriter; fixed, equal axes."""
    if not _pillow_available():
        raise ImportError("animate_poses writes GIFs with Pillow, which is not installed: pip install pillow")
    path = Path(path)
    if path.suffix.lower() != ".gif":
        raise ValueError(f"animate_poses writes GIF files; the path must end in .gif, found '{path.name}'")
    if not (fps > 0 and math.isfinite(fps)):
        raise ValueError(f"animate_poses: fps must be a positive number, found {fps!r}")
    seq = to_plot_frame(_pose_array(poses, "animate_poses: poses", batched=True))  # (T, 17, 3) plot axes
    fig = _new_figure(1, 1)
    ax = fig.add_subplot(projection="3d")
    _style_axes(ax, *_cube([seq]), title or "")
    lines = _draw_skeleton(ax, seq[0], MAIN_STYLE)

    def show(t: int) -> list[Any]:
        for line, (child, parent) in zip(lines, BONES):
            line.set_data_3d(*seq[t, [child, parent]].T)
        return lines

    anim = FuncAnimation(fig, show, frames=len(seq), interval=1000.0 / fps)
    return atomic_write_path(path, lambda tmp: anim.save(tmp, writer=PillowWriter(fps=fps)))


# ----------------------------------------------------------------------------- helpers


def _pillow_available() -> bool:
    return importlib.util.find_spec("PIL") is not None


def _pose_array(value: Any, what: str, batched: bool = False) -> np.ndarray:
    """numpy/torch to float64 (17, 3), or (B, 17, 3) with ``batched``; finite values only."""
    if hasattr(value, "detach"):
        value = value.detach().cpu().numpy()
    arr = np.asarray(value, dtype=np.float64)
    ndim = 3 if batched else 2
    if arr.ndim != ndim or arr.shape[-2:] != (NUM_JOINTS, 3) or len(arr) == 0:
        expected = "(B, 17, 3)" if batched else "(17, 3)"
        raise ValueError(f"{what}: expected shape {expected}, found {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{what}: contains NaN or infinite coordinates")
    return arr


def _sample_arrays(sample: dict[str, Any], where: str) -> dict[str, np.ndarray]:
    unknown = sorted(set(sample) - set(SAMPLE_KEYS))
    if unknown:
        raise KeyError(f"{where}: unknown keys {unknown}; expected some of {list(SAMPLE_KEYS)}")
    if sample.get("initial") is None:
        raise KeyError(f"{where}: the 'initial' pose is required")
    return {key: _pose_array(sample[key], f"{where}: {key}", batched=key == "hypotheses")
            for key in ("initial", "refined", "hypotheses", "ground_truth") if sample.get(key) is not None}


Panel = tuple[str, str, "np.ndarray | None", "np.ndarray | None"]  # kind, title, pose, hypotheses


def _panels(sample: dict[str, np.ndarray]) -> list[Panel]:
    """(kind, title, pose (17, 3) or None, hypotheses (H, 17, 3) or None) per panel, in plot axes."""
    plot = {k: to_plot_frame(v) for k, v in sample.items()}
    panels: list[Panel] = [("initial", "Initial", plot["initial"], None)]
    if "refined" in plot or "hypotheses" in plot:
        title = "Refined" if "refined" in plot else "Hypotheses"
        if "hypotheses" in plot:
            title += f" (H = {len(plot['hypotheses'])})"
        panels.append(("refined", title, plot.get("refined"), plot.get("hypotheses")))
    if "ground_truth" in plot:
        panels.append(("ground_truth", "Ground truth", plot["ground_truth"], None))
    return panels


def _new_figure(rows: int, cols: int) -> Figure:
    fig = Figure(figsize=(PANEL_INCHES * cols, PANEL_INCHES * rows), layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def _draw_row(fig: Figure, row: int, rows: int, panels: list[Panel]) -> list[Any]:
    """One 3D axes per panel in ``row``; the row's panels share one cube of limits."""
    centre, half = _cube([a for *_, pose, hyp in panels for a in (pose, hyp) if a is not None])
    axes = []
    for c, (_, name, pose, hyp) in enumerate(panels):
        ax = fig.add_subplot(rows, len(panels), row * len(panels) + c + 1, projection="3d")
        _style_axes(ax, centre, half, name)
        for h in hyp if hyp is not None else ():
            _draw_skeleton(ax, h, HYPOTHESIS_STYLE)
        if pose is not None:
            _draw_skeleton(ax, pose, MAIN_STYLE)
        axes.append(ax)
    return axes


def _cube(arrays: list[np.ndarray]) -> tuple[np.ndarray, float]:
    """Centre and half-width of a cube holding every point (equal scaling on the three axes)."""
    pts = np.concatenate([a.reshape(-1, 3) for a in arrays])  # (P, 3)
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    half = float(np.max(hi - lo)) / 2 * 1.05
    return (lo + hi) / 2, half if half > 0 else 0.5


def _style_axes(ax: Any, centre: np.ndarray, half: float, title: str) -> None:
    ax.set_xlim(centre[0] - half, centre[0] + half)
    ax.set_ylim(centre[1] - half, centre[1] + half)
    ax.set_zlim(centre[2] - half, centre[2] + half)
    ax.set_xlabel("x", fontsize=7)
    ax.set_ylabel("z (depth)", fontsize=7)
    ax.set_zlabel("-y (up)", fontsize=7)
    ax.tick_params(labelsize=6)
    ax.locator_params(nbins=4)
    ax.set_box_aspect((1, 1, 1))
    ax.view_init(elev=12, azim=-70)
    ax.set_title(title, fontsize=9)


def _draw_skeleton(ax: Any, pose: np.ndarray, style: dict[str, float]) -> list[Any]:
    """The 16 bones of one pose (17, 3) in plot axes, coloured by body side."""
    lines = []
    for child, parent in BONES:
        seg = pose[[child, parent]]  # (2, 3)
        (line,) = ax.plot(seg[:, 0], seg[:, 1], seg[:, 2], color=SIDE_COLOURS[bone_side(child)], **style)
        lines.append(line)
    return lines


def _pick_column(csv_path: Path, columns: list[str], name: str) -> str:
    for column in (f"sampler.{name}", name):
        if column in columns:
            return column
    raise KeyError(f"{csv_path}: no column 'sampler.{name}' or '{name}'; columns are {columns}")


def _number(csv_path: Path, line: int, column: str, text: str | None) -> float:
    try:
        value = float(text)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        raise ValueError(f"{csv_path}, line {line}: column '{column}' must be a number, found {text!r}") from None
    if not math.isfinite(value):
        raise ValueError(f"{csv_path}, line {line}: column '{column}' is {text!r}")
    return value


def _integer(csv_path: Path, line: int, column: str, text: str | None) -> int:
    value = _number(csv_path, line, column, text)
    if value != int(value) or value < 1:
        raise ValueError(f"{csv_path}, line {line}: column '{column}' must be a positive integer, found {text!r}")
    return int(value)
