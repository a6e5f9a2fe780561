"""The prediction overlay: the input frame with its 2D keypoints beside the lifted 3D pose.

Like :mod:`drpose.vis.poses`: matplotlib's Agg canvas without pyplot. The artists are made once and only their
data change from frame to frame (a video renders at several frames per second); :meth:`Overlay.render`
returns RGB pixels for the MP4 writer, :meth:`Overlay.save` writes a PNG.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from drpose.geometry.skeleton import BONES
from drpose.vis.poses import SIDE_COLOURS, bone_side, save_figure, to_plot_frame

PANEL_INCHES = 4.8
DPI = 100
HALF_EXTENT_M = 1.0  # the 3D panel shows a 2 m cube around the root: a standing adult fits, scale is stable
# Seen from near the camera (azimuth -90 looks along the camera's depth axis), a little from the side and above.
VIEW = {"elev": 10.0, "azim": -75.0}
SIDES = tuple(SIDE_COLOURS)  # left, right, centre
_SIDE_BONES = {side: [b for b in BONES if bone_side(b[0]) == side] for side in SIDES}


def side_polylines(pose: np.ndarray, side: str) -> np.ndarray:
    """The bones of one body side as one polyline (segments separated by NaN rows): (..., 3 * bones, D)."""
    bones = _SIDE_BONES[side]
    seg = np.stack([pose[..., [c for c, _ in bones], :], pose[..., [p for _, p in bones], :],
                    np.full(pose.shape[:-2] + (len(bones), pose.shape[-1]), np.nan)], axis=-2)  # (..., B, 3, D)
    return seg.reshape(pose.shape[:-2] + (3 * len(bones), pose.shape[-1]))


class Overlay:
    """A two-panel figure for ``width`` x ``height`` frames: image + 2D keypoints | 3D pose and hypotheses."""

    def __init__(self, width: int, height: int) -> None:
        aspect = width / height
        self.size = (width, height)
        self.fig = Figure(figsize=(PANEL_INCHES * (aspect + 1.0), PANEL_INCHES), dpi=DPI)
        FigureCanvasAgg(self.fig)
        split = aspect / (aspect + 1.0)
        ax = self.fig.add_axes((0.0, 0.0, split, 0.92))
        ax.set_axis_off()
        self.image = ax.imshow(np.zeros((height, width, 4), np.uint8), interpolation="bilinear")
        ax.set_xlim(-0.5, width - 0.5)
        ax.set_ylim(height - 0.5, -0.5)
        self.bones_2d = {s: ax.plot([], [], color=SIDE_COLOURS[s], linewidth=2.0)[0] for s in SIDES}
        self.joints_2d = ax.plot([], [], "o", markersize=3, color="white", markeredgecolor="black",
                                 markeredgewidth=0.5)[0]
        self.note = ax.text(0.02, 0.97, "", transform=ax.transAxes, va="top", fontsize=11, color="white",
                            bbox={"facecolor": "black", "alpha": 0.6, "edgecolor": "none"})
        ax3 = self.fig.add_axes((split, 0.02, 1.0 - split, 0.9), projection="3d")
        h = HALF_EXTENT_M
        ax3.set_xlim(-h, h)
        ax3.set_ylim(-h, h)
        ax3.set_zlim(-h, h)
        ax3.set_box_aspect((1, 1, 1))
        ax3.view_init(**VIEW)
        for label, axis in (("x (m)", ax3.set_xlabel), ("depth (m)", ax3.set_ylabel), ("up (m)", ax3.set_zlabel)):
            axis(label, fontsize=7)
        for ticks in (ax3.set_xticks, ax3.set_yticks, ax3.set_zticks):
            ticks([-h, 0.0, h])  # few tick labels: text is most of the drawing time
        ax3.tick_params(labelsize=6)
        self.hyps_3d = {s: ax3.plot([], [], [], color=SIDE_COLOURS[s], linewidth=0.7, alpha=0.25)[0] for s in SIDES}
        self.bones_3d = {s: ax3.plot([], [], [], color=SIDE_COLOURS[s], linewidth=2.4)[0] for s in SIDES}
        self.title = self.fig.suptitle("", fontsize=10)

    def draw(self, image: np.ndarray, kp_2d: np.ndarray | None, pose_3d: np.ndarray | None,
             hypotheses: np.ndarray | None = None, title: str = "", note: str = "") -> None:
        """``image`` (H, W, 3) RGB; ``kp_2d`` (17, 2) pixels; ``pose_3d`` (17, 3) and ``hypotheses`` (H, 17, 3)
        in metres, camera frame, root-relative; ``note`` is written over the image (e.g. no person)."""
        if image.shape[1::-1] != self.size:
            raise ValueError(f"Overlay: made for {self.size} frames, found an image of {image.shape[1::-1]}")
        rgba = np.empty(image.shape[:2] + (4,), np.uint8)  # RGBA uint8 is drawn without a colour conversion
        rgba[..., :3], rgba[..., 3] = image, 255
        self.image.set_data(rgba)
        for s in SIDES:
            line = side_polylines(kp_2d, s) if kp_2d is not None else np.empty((0, 2))
            self.bones_2d[s].set_data(line[:, 0], line[:, 1])
            line = side_polylines(to_plot_frame(pose_3d), s) if pose_3d is not None else np.empty((0, 3))
            self.bones_3d[s].set_data_3d(line[:, 0], line[:, 1], line[:, 2])
            line = (side_polylines(to_plot_frame(hypotheses), s).reshape(-1, 3) if hypotheses is not None
                    else np.empty((0, 3)))
            self.hyps_3d[s].set_data_3d(line[:, 0], line[:, 1], line[:, 2])
        pts = kp_2d if kp_2d is not None else np.empty((0, 2))
        self.joints_2d.set_data(pts[:, 0], pts[:, 1])
        self.note.set_text(note)
        self.note.set_visible(bool(note))
        self.title.set_text(title)

    def render(self) -> np.ndarray:
        """The figure's pixels (H, W, 3) uint8, cropped to even sizes (video encoders need them)."""
        self.fig.canvas.draw()
        rgb = np.asarray(self.fig.canvas.buffer_rgba())[..., :3]
        return np.ascontiguousarray(rgb[: rgb.shape[0] // 2 * 2, : rgb.shape[1] // 2 * 2])

    def save(self, path: str | Path) -> Path:
        return save_figure(self.fig, path, dpi=DPI)
