"""Figures: files written and valid, panels/bones/colours as specified, equal axes, upright camera frame."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch
from matplotlib.colors import to_rgba

from drpose.geometry.skeleton import LEFT, RIGHT
from drpose.vis import poses as vis

from helpers import plot_pose_grid

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
# A person standing in front of the camera, camera frame in metres (y points down): head up, feet down.
STANDING = np.array([
    (0, 0, 0), (-0.13, 0, 0), (-0.14, 0.45, 0), (-0.15, 0.9, 0.05), (0.13, 0, 0), (0.14, 0.45, 0),
    (0.15, 0.9, 0.05), (0, -0.23, 0), (0, -0.48, 0), (0, -0.6, -0.05), (0, -0.72, 0), (0.15, -0.48, 0),
    (0.3, -0.25, 0), (0.35, -0.02, -0.05), (-0.15, -0.48, 0), (-0.3, -0.25, 0), (-0.35, -0.02, -0.05),
])


def hypotheses(h: int) -> np.ndarray:
    return STANDING[None] + np.random.default_rng(0).normal(scale=0.02, size=(h, 17, 3))  # (H, 17, 3)


def leftovers(folder: Path, keep: set[str]) -> list[str]:
    return sorted(p.name for p in folder.iterdir() if p.name not in keep)


def test_plot_poses_3d_panels_and_bone_lines(tmp_path) -> None:
    path = tmp_path / "out" / "poses.png"
    fig = vis.plot_poses_3d(STANDING + 0.01, STANDING, hypotheses(3), STANDING, title="row 7", path=path)
    assert path.read_bytes()[:8] == PNG_MAGIC
    assert leftovers(path.parent, {"poses.png"}) == []  # atomic write leaves no temp file
    assert len(fig.axes) == 3
    assert [len(ax.lines) for ax in fig.axes] == [16, 16 * (3 + 1), 16]  # 16 bones per skeleton
    assert [ax.get_title() for ax in fig.axes] == ["Initial", "Refined (H = 3)", "Ground truth"]
    assert fig._suptitle.get_text() == "row 7"


def test_predictor_only_figure_has_two_panels() -> None:
    fig = vis.plot_poses_3d(torch.tensor(STANDING), ground_truth=STANDING)  # torch input accepted
    assert [ax.get_title() for ax in fig.axes] == ["Initial", "Ground truth"]


def test_camera_frame_is_drawn_upright() -> None:
    ax = vis.plot_poses_3d(STANDING).axes[0]
    # Bones are ordered by child joint 1..16: line 9 is Head (10) <- Neck/Nose (9).
    xs, ys, zs = ax.lines[9].get_data_3d()
    np.testing.assert_allclose(xs, [0.0, 0.0])  # x stays x
    np.testing.assert_allclose(ys, [0.0, -0.05])  # depth axis is camera z
    np.testing.assert_allclose(zs, [0.72, 0.6])  # up is -y: the head is above the neck
    _, _, foot_z = ax.lines[2].get_data_3d()  # RFoot (3) <- RKnee (2)
    np.testing.assert_allclose(foot_z, [-0.9, -0.45])


def test_left_and_right_bones_coloured_differently() -> None:
    ax = vis.plot_poses_3d(STANDING).axes[0]
    colours = {child: to_rgba(line.get_color()) for child, line in zip(range(1, 17), ax.lines)}
    assert {colours[j] for j in LEFT} == {to_rgba(vis.SIDE_COLOURS["left"])}
    assert {colours[j] for j in RIGHT} == {to_rgba(vis.SIDE_COLOURS["right"])}
    assert {colours[j] for j in (7, 8, 9, 10)} == {to_rgba(vis.SIDE_COLOURS["centre"])}
    assert len({colours[LEFT[0]], colours[RIGHT[0]], colours[7]}) == 3


def test_hypotheses_thin_and_translucent_under_refined() -> None:
    ax = vis.plot_poses_3d(STANDING, STANDING, hypotheses(2)).axes[1]
    hyp, main = ax.lines[:32], ax.lines[32:]
    assert len(main) == 16
    assert all(line.get_alpha() < 0.5 and line.get_linewidth() < 1.0 for line in hyp)
    assert all(line.get_alpha() == 1.0 and line.get_linewidth() > 2.0 for line in main)


def test_equal_axis_ranges_shared_by_panels() -> None:
    initial = STANDING * np.array([3.0, 1.0, 1.0])  # 2.1 m wide, 1.62 m tall: the cube follows the width
    fig = vis.plot_poses_3d(initial, STANDING, ground_truth=STANDING)
    limits = np.array([(ax.get_xlim(), ax.get_ylim(), ax.get_zlim()) for ax in fig.axes])  # (3, 3, 2)
    for lims in limits:
        widths = lims[:, 1] - lims[:, 0]
        np.testing.assert_allclose(widths, widths[0])
        assert widths[0] >= 2.1
        assert lims[0, 0] <= -1.05 and lims[0, 1] >= 1.05  # x of the wide wrists
        assert lims[2, 0] <= -0.9 and lims[2, 1] >= 0.72  # up: feet at -0.9, head at 0.72
    np.testing.assert_allclose(limits, limits[[0, 0, 0]])
    for ax in fig.axes:
        aspect = ax.get_box_aspect()
        assert aspect[0] == pytest.approx(aspect[1]) == pytest.approx(aspect[2])


def test_plot_poses_3d_shape_errors() -> None:
    with pytest.raises(ValueError, match=r"plot_poses_3d: initial: expected shape \(17, 3\), found \(16, 3\)"):
        vis.plot_poses_3d(np.zeros((16, 3)))
    with pytest.raises(ValueError, match=r"hypotheses: expected shape \(B, 17, 3\), found \(17, 3\)"):
        vis.plot_poses_3d(STANDING, STANDING, hypotheses=STANDING)
    with pytest.raises(ValueError, match="refined: contains NaN"):
        vis.plot_poses_3d(STANDING, np.full((17, 3), np.nan))


def test_pose_grid(tmp_path) -> None:
    samples = [{"initial": STANDING, "refined": STANDING, "hypotheses": hypotheses(2), "ground_truth": STANDING,
                "title": f"sample {i}"} for i in range(2)]
    fig = plot_pose_grid(samples, tmp_path / "grid.png")
    assert (tmp_path / "grid.png").read_bytes()[:8] == PNG_MAGIC
    assert len(fig.axes) == 6
    assert [len(ax.lines) for ax in fig.axes] == [16, 48, 16] * 2
    assert fig.axes[3].get_title() == "sample 1\nInitial"
    with pytest.raises(ValueError, match=r"sample 1 has panels \['initial'\] but sample 0 has"):
        plot_pose_grid([samples[0], {"initial": STANDING}], tmp_path / "bad.png")
    with pytest.raises(KeyError, match=r"sample 0: unknown keys \['gt'\]"):
        plot_pose_grid([{"initial": STANDING, "gt": STANDING}], tmp_path / "bad.png")
    assert not (tmp_path / "bad.png").exists()


def write_csv(path: Path, text: str) -> Path:
    path.write_text(text)
    return path


def test_error_vs_hk_lines_per_k(tmp_path) -> None:
    csv_path = write_csv(tmp_path / "summary.csv", "sampler.H,sampler.K,j_agg/mpjpe,mean/mpjpe\n"
                         "5,1,46,50\n1,1,50,50\n10,1,45,50\n1,5,49,50\n5,5,44,50\n10,5,42,50\n5,5,46,50\n")
    fig = vis.plot_error_vs_hk(csv_path, path=tmp_path / "hk.png")
    assert (tmp_path / "hk.png").read_bytes()[:8] == PNG_MAGIC
    lines = fig.axes[0].lines
    assert [line.get_label() for line in lines] == ["K = 1", "K = 5"]
    np.testing.assert_array_equal(lines[0].get_xdata(), [1, 5, 10])
    np.testing.assert_allclose(lines[0].get_ydata(), [50, 46, 45])
    np.testing.assert_allclose(lines[1].get_ydata(), [49, (44 + 46) / 2, 42])  # repeated (H, K): mean
    assert fig.axes[0].get_ylabel() == "j_agg/mpjpe"


def test_error_vs_hk_plain_columns_and_errors(tmp_path) -> None:
    csv_path = write_csv(tmp_path / "plain.csv", "H,K,j_agg/mpjpe\n1,2,40\n20,2,38.5\n")
    np.testing.assert_allclose(vis.plot_error_vs_hk(csv_path).axes[0].lines[0].get_ydata(), [40, 38.5])
    with pytest.raises(KeyError, match=r"no metric column 'mean/mpjpe'; columns are \['H', 'K', 'j_agg/mpjpe'\]"):
        vis.plot_error_vs_hk(csv_path, metric="mean/mpjpe")
    no_h = write_csv(tmp_path / "no_h.csv", "K,j_agg/mpjpe\n1,40\n")
    with pytest.raises(KeyError, match=r"no_h\.csv: no column 'sampler\.H' or 'H'"):
        vis.plot_error_vs_hk(no_h)
    bad = write_csv(tmp_path / "bad.csv", "H,K,j_agg/mpjpe\n1,2,40\n5,2,abc\n")
    with pytest.raises(ValueError, match=r"bad\.csv, line 3: column 'j_agg/mpjpe' must be a number, found 'abc'"):
        vis.plot_error_vs_hk(bad)
    frac = write_csv(tmp_path / "frac.csv", "H,K,j_agg/mpjpe\n1.5,2,40\n")
    with pytest.raises(ValueError, match=r"line 2: column 'H' must be a positive integer, found '1\.5'"):
        vis.plot_error_vs_hk(frac)


def test_animate_poses_gif(tmp_path) -> None:
    from PIL import Image

    walk = STANDING[None] + np.array([0.1, 0.0, 0.0]) * np.arange(4)[:, None, None]  # (4, 17, 3)
    path = vis.animate_poses(walk, tmp_path / "walk.gif", fps=10)
    assert path.read_bytes()[:6] == b"GIF89a"
    with Image.open(path) as gif:
        assert gif.n_frames == 4
    assert leftovers(tmp_path, {"walk.gif"}) == []
    with pytest.raises(ValueError, match=r"path must end in \.gif, found 'walk\.mp4'"):
        vis.animate_poses(walk, tmp_path / "walk.mp4")
    with pytest.raises(ValueError, match=r"poses: expected shape \(B, 17, 3\), found \(17, 3\)"):
        vis.animate_poses(STANDING, tmp_path / "one.gif")


def test_animate_poses_without_pillow(tmp_path, monkeypatch) -> None:
    monkeypatch.setattr(vis, "_pillow_available", lambda: False)
    with pytest.raises(ImportError, match="Pillow, which is not installed: pip install pillow"):
        vis.animate_poses(STANDING[None], tmp_path / "a.gif")


def test_failed_save_keeps_previous_file(tmp_path, monkeypatch) -> None:
    path = tmp_path / "fig.png"
    fig = vis.plot_poses_3d(STANDING, path=path)
    before = path.read_bytes()

    def broken_savefig(target, **kwargs):
        Path(target).write_bytes(b"half a png")
        raise RuntimeError("disk full")

    monkeypatch.setattr(fig, "savefig", broken_savefig)
    with pytest.raises(RuntimeError, match="disk full"):
        vis.save_figure(fig, path)
    assert path.read_bytes() == before
    assert leftovers(tmp_path, {"fig.png"}) == []
