"""The exported sampler (ONNX graphs + onnxruntime runner) against eager ``refine``, the fp32 reference."""

from __future__ import annotations

import copy

import numpy as np
import pytest
import torch

pytest.importorskip("onnxruntime", reason="onnxruntime not installed (pip install -e '.[export]')")
pytest.importorskip("onnxscript", reason="onnxscript not installed (torch.onnx.export needs it; '.[export]')")

from drpose.checkpoints.files import save_checkpoint  # noqa: E402
from drpose.export.cli import export  # noqa: E402
from drpose.export.onnx_runner import META_FILE, OnnxSampler  # noqa: E402
from drpose.lit.build import drpose_module  # noqa: E402
from drpose.lit.drpose_module import DRPoseModule  # noqa: E402

from conftest import compose  # noqa: E402

# Small networks of the default kinds, so that the export takes seconds.
CFG = {
    "predictor": {"name": "dcgct", "dim": 32, "depth": 1, "num_heads": 2, "local_dim": 8},
    "refiner": {"name": "sgct_prm", "dim": 16, "num_layers": 1, "num_heads": 2, "prm_hidden": 32},
    "diffusion": {"T": 1000, "s": 0.008, "clamp": 1.1},
    "sampler": {"method": "ddim", "H": 3, "K": 4, "eta": 1.0, "flip": True, "seed": 5, "chunk_rows": 65536,
                "precision": "fp32"},
    "optim": {"lr": 1e-3},
    "stages": {"refiner": {"loss": "mpjpe", "val_H": 1, "val_K": 1}},
}


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    """A random-weight module saved as a drpose checkpoint, exported through the CLI's ``export``."""
    tmp = tmp_path_factory.mktemp("export")
    torch.manual_seed(0)
    module = drpose_module(copy.deepcopy(CFG)).eval()
    # Non-trivial PRM gates and adjacency: perturb every parameter a little.
    with torch.no_grad():
        for p in module.parameters():
            p.add_(0.05 * torch.randn_like(p))
    ckpt = tmp / "refiner.ckpt"
    save_checkpoint({"kind": "drpose", "cfg": copy.deepcopy(CFG), "state_dict": module.state_dict()}, ckpt)
    cfg = compose("export", tmp, [f"ckpt_path={ckpt}", f"out_dir={tmp / 'onnx'}", "check_poses=4"])
    meta = export(cfg)
    return module, tmp / "onnx", meta


def poses(n: int, seed: int = 1) -> torch.Tensor:
    return 0.3 * torch.randn(n, 17, 2, generator=torch.Generator().manual_seed(seed))


def eager(module: DRPoseModule, x: torch.Tensor, ids: torch.Tensor, H: int, K: int, seed: int):
    with torch.inference_mode():
        initial = module.initial(x)
        hyps, _ = module.hypotheses({"pose_2d": x, "index": ids}, initial, H=H, K=K, flip=True, seed=seed)
    return initial, hyps


def test_export_writes_graphs_and_meta(exported):
    _, folder, meta = exported
    assert (folder / "predictor.onnx").is_file() and (folder / "ddim_step.onnx").is_file()
    assert (folder / META_FILE).is_file()
    assert meta["format"] == "onnx" and meta["diffusion"] == CFG["diffusion"]
    # The CLI's own check ran both paths: fp32 rounding differences only (1e-3 mm = 1e-6 m).
    assert meta["check"]["hypotheses_max_abs_mm"] < 1e-3


@pytest.mark.parametrize("H,K", [(1, 1), (4, 5)])
def test_runner_equals_eager_refine(exported, H, K):
    """Same seed, same sample ids: the runner's hypotheses are eager's up to kernel rounding (1e-4 mm in
    MPJPE of the mean, 1e-3 mm per coordinate), in batches that split samples across calls."""
    module, folder, _ = exported
    x, ids = poses(11), torch.arange(100, 111)
    init_e, hyps_e = eager(module, x, ids, H, K, seed=7)
    runner = OnnxSampler(folder, threads=1)
    init_r = runner.initial(x.numpy(), rows_per_call=4)
    hyps_r = runner.hypotheses(x.numpy(), init_r, ids.numpy(), H=H, K=K, seed=7, rows_per_call=2 * H * 3)
    assert np.abs(init_r - init_e.numpy()).max() * 1e3 < 1e-3
    assert np.abs(hyps_r - hyps_e.numpy()).max() * 1e3 < 1e-3
    err = lambda h: np.linalg.norm(h.mean(1) - init_e.numpy(), axis=-1).mean() * 1e3  # noqa: E731
    assert abs(err(hyps_r) - err(hyps_e.numpy())) < 1e-4
    assert np.abs(hyps_r[:, :, 0]).max() == 0.0  # root-relative, as DRPoseModule.hypotheses


def test_runner_noise_is_keyed_like_eager(exported):
    """A different seed gives other hypotheses; hypothesis i does not depend on H (counter-based noise)."""
    module, folder, _ = exported
    x, ids = poses(3), torch.arange(3)
    runner = OnnxSampler(folder, threads=1)
    init = runner.initial(x.numpy())
    h2 = runner.hypotheses(x.numpy(), init, ids.numpy(), H=2, K=3, seed=0)
    h4 = runner.hypotheses(x.numpy(), init, ids.numpy(), H=4, K=3, seed=0)
    other = runner.hypotheses(x.numpy(), init, ids.numpy(), H=2, K=3, seed=1)
    assert np.abs(h4[:, :2] - h2).max() < 1e-5
    assert np.abs(other - h2).max() > 1e-3


def test_runner_errors(exported, tmp_path):
    _, folder, _ = exported
    runner = OnnxSampler(folder, threads=1)
    x = poses(2).numpy()
    with pytest.raises(ValueError, match="flip"):
        runner.hypotheses(x, runner.initial(x), np.arange(2), H=2, K=1, flip=False)
    with pytest.raises(FileNotFoundError, match="drpose-export"):
        OnnxSampler(tmp_path)


def test_export_unknown_format(exported, tmp_path):
    with pytest.raises(ValueError, match="format=tflite"):
        export(compose("export", tmp_path, ["ckpt_path=unused.ckpt", "format=tflite"]))


def test_export_refuses_the_paper_conditioning(tmp_path):
    """The graphs condition on the flip-averaged pose: a refiner.condition=paper checkpoint is refused (one line)."""
    from drpose.errors import UserError

    cfg = copy.deepcopy(CFG)
    cfg["refiner"]["condition"] = "paper"
    module = drpose_module(copy.deepcopy(cfg)).eval()
    ckpt = tmp_path / "paper.ckpt"
    save_checkpoint({"kind": "drpose", "cfg": cfg, "state_dict": module.state_dict()}, ckpt)
    with pytest.raises(UserError, match="refiner.condition=paper.*flip_mean"):
        export(compose("export", tmp_path, [f"ckpt_path={ckpt}", f"out_dir={tmp_path / 'onnx'}"]))


def test_bench_export_row(exported):
    """The benchmark's export row (drpose.bench.export_row) on the small networks: it exports, runs the graphs
    in onnxruntime and times them in alternation with eager sampling; same seed, same noise: fp32 rounding only."""
    from drpose.bench.export_row import MATCH_MM, bench_export
    from drpose.bench.timing import paired_rates

    module, _, _ = exported
    timer = lambda fns, items: paired_rates(fns, items, torch.device("cpu"), 0.0)  # noqa: E731
    row = bench_export(module, poses(3), torch.arange(3), H=2, K=3, timer=timer, threads=1)
    assert (row["H"], row["K"], row["batch"], row["threads"]) == (2, 3, 3, 1)
    assert row["max_abs_diff_mm"] < MATCH_MM and row["matches_eager"] is True
    assert row["speedup_vs_eager"] == pytest.approx(row["poses_per_s"] / row["eager_poses_per_s"])
    assert row["poses_per_s"] > 0 and row["eager_poses_per_s"] > 0 and row["export_seconds"] > 0
