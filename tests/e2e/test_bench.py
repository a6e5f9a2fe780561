"""The benchmark package (`python -m drpose.bench`): CLI parsing, FLOP counting, and a --quick run's bench.json.

Nothing here asserts on speed: only the layout, positivity and identities that hold on any machine.
"""

from __future__ import annotations

import json
import math

import pytest
import torch
import torch.nn.functional as F

from drpose.bench.cli import main, parse_args, parse_grid
from drpose.bench.flops import count_flops
from drpose.bench.report import format_report
from drpose.bench.targets import add_comparisons
from drpose.bench.timing import median_rate


def test_parse_grid_pairs_and_errors() -> None:
    assert parse_grid("200x100") == [(200, 100)]
    assert parse_grid("1x1, 10X10") == [(1, 1), (10, 10)]
    for bad in ("200-100", "0x5", "10x", "axb"):
        with pytest.raises(ValueError, match=rf"--grid: expected HxK pairs .* got '{bad}'"):
            parse_grid(bad)


def test_cli_rejects_bad_options(capsys: pytest.CaptureFixture[str], tmp_path) -> None:
    with pytest.raises(SystemExit):
        parse_args(["--threads", "0"])
    assert "--threads must be >= 1, got 0" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        parse_args(["--ckpt", str(tmp_path / "missing.ckpt")])
    assert f"--ckpt {tmp_path / 'missing.ckpt'}: no such file" in capsys.readouterr().err
    if not torch.cuda.is_available():
        with pytest.raises(SystemExit):
            parse_args(["--device", "cuda"])
        assert "--device cuda: torch sees no CUDA device" in capsys.readouterr().err


def test_count_flops_matches_hand_counts() -> None:
    # Linear (B, in) -> (B, out): 2 * B * in * out multiply-adds counted as 2 FLOPs each.
    layer = torch.nn.Linear(6, 5)
    assert count_flops(lambda: layer(torch.randn(7, 6))) == 2 * 7 * 6 * 5
    # Attention (B, h, J, d): Q K^T and A V, each 2 * B * h * J * J * d (the CPU kernel is counted too).
    q = torch.randn(3, 4, 17, 24)
    assert count_flops(lambda: F.scaled_dot_product_attention(q, q, q)) == 2 * (2 * 3 * 4 * 17 * 17 * 24)


def test_refiner_flops_match_a_hand_count() -> None:
    """SGCT + PRM (5 layers, C = 96, 4 heads, 17 joints) per row, every GEMM by hand (incl. in-place addmm_)."""
    from drpose.models.registry import build_refiner

    J, C, L = 17, 96, 5
    mm = lambda m, k, n: 2 * m * k * n  # noqa: E731
    cheb_mix = lambda c: mm(2 * J, J, c)  # T1, T2 applied to the joints  # noqa: E731
    cheb = lambda cin, cout: cheb_mix(cin) + 3 * mm(J, cin, cout)  # noqa: E731
    layer = (mm(J, C, 6 * C)  # modulation
             + mm(J, C, 3 * C) + 2 * (2 * 4 * J * J * (C // 4)) + mm(J, C, C)  # qkv, attention, proj
             + 2 * mm(J, J, C) + mm(J, C, 2 * C) + mm(J, 2 * C, C)  # graph feed-forward
             + 2 * cheb(C, C))  # residual Chebyshev block
    out_conv = mm(J, C, 3 * 3) + mm(J, 3 * J, 3)  # project to 3 terms x 3, then mix the joints
    prm = mm(1, 6 * J, 1024) + mm(1, 1024, 2 * J)
    per_row = cheb(6, C) + cheb(2, C) + mm(1, C, 2 * C) + mm(1, 2 * C, C) + L * layer + out_conv + prm
    model = build_refiner("sgct_prm").eval()
    n = 3
    args = (torch.randn(n, J, 3), torch.randn(n, J, 3), torch.randn(n, J, 2), torch.randint(0, 1000, (n,)))
    with torch.inference_mode():
        assert count_flops(lambda: model(*args)) == n * per_row
    assert 33e6 < per_row < 35e6  # docs/method.md#cost: ~35 MFLOP per refiner pass


def test_median_rate_is_bounded_by_the_work_time() -> None:
    # Each call sleeps >= 10 ms, so no repeat can exceed 100 items per 10 ms (whatever the machine load).
    import time

    calls = []
    rate = median_rate(lambda: (calls.append(1), time.sleep(0.01)), 100, torch.device("cpu"), min_time=0.05)
    assert 0 < rate <= 100 / 0.01
    assert len(calls) >= 1 + 1  # warm-up + at least one timed repeat


@pytest.fixture(scope="module")
def quick_result(tmp_path_factory) -> dict:
    tmp = tmp_path_factory.mktemp("bench")
    out = tmp / "bench.json"
    threads = torch.get_num_threads()
    try:
        # Left out here: the compiled rows (tens of seconds of compile; tests/unit/test_compiled_sampler.py checks
        # the compiled sampler against eager) and the export row (the ONNX export of the full-size networks, a
        # minute; tests/e2e/test_export.py checks the exported sampler against eager). The bf16, eval and
        # contended rows at H=2, K=2 (the full run's 10 x 10 in bf16 is slow where the CPU has no bf16 units).
        main(["--quick", "--threads", "1", "--no-compile", "--no-export", "--bf16-hk", "2x2", "--contended-hk", "2x2",
              "--out", str(out), "--cache-dir", str(tmp / "cache")])
    finally:
        torch.set_num_threads(threads)
    return json.loads(out.read_text())


def _positive(value) -> bool:
    return isinstance(value, (int, float)) and math.isfinite(value) and value > 0


def test_quick_run_layout(quick_result: dict) -> None:
    r = quick_result
    assert set(r["machine"]) >= {"device", "threads", "torch", "fp32_matmul_gflops", "bf16_matmul_gflops"}
    assert r["machine"]["device"] == "cpu" and r["machine"]["threads"] == 1
    assert r["machine"]["torch"] == torch.__version__
    assert _positive(r["machine"]["fp32_matmul_gflops"]) and _positive(r["machine"]["bf16_matmul_gflops"])
    assert [(s["H"], s["K"]) for s in r["sampling"]] == [(1, 1), (10, 1), (1, 10), (10, 10)]
    for s in r["sampling"]:
        assert set(s) >= {"H", "K", "batch", "flip", "poses_per_s", "gflops", "fraction_of_fp32_matmul"}
        assert s["flip"] is True and s["batch"] == 4
        assert all(_positive(s[k]) for k in ("poses_per_s", "gflops", "fraction_of_fp32_matmul"))
    assert r["training"]["batch"] == 32 and _positive(r["training"]["samples_per_s"])
    assert r["predictor"]["name"] == "dcgct" and _positive(r["predictor"]["poses_per_s"])
    assert _positive(r["peak_memory_mb"])
    assert set(r["naive"]) >= {"H", "K", "poses_per_s"} and (r["naive"]["H"], r["naive"]["K"]) == (10, 1)
    assert _positive(r["naive"]["poses_per_s"])
    b = r["bf16"]
    assert set(b) >= {"poses_per_s", "mpjpe_fp32", "mpjpe_bf16", "delta_mm"}
    assert _positive(b["poses_per_s"]) and _positive(b["mpjpe_fp32"]) and _positive(b["mpjpe_bf16"])
    assert b["delta_mm"] == pytest.approx(b["mpjpe_bf16"] - b["mpjpe_fp32"])
    assert r["refiner_profile"] and all(_positive(e["self_ms"]) for e in r["refiner_profile"][:3])
    assert (b["H"], b["K"]) == (2, 2) and b["compile"] is False and b["test_poses"] == 8
    assert b["speedup"] == pytest.approx(b["poses_per_s"] / b["poses_per_s_fp32"])
    assert "data=synthetic" in b["poses"] and r["settings"]["data"] == "synthetic"
    e = r["eval"]
    assert (e["H"], e["K"], e["poses"]) == (2, 2, 8) and _positive(e["poses_per_s"])
    assert e["vs_sampling"] == pytest.approx(e["poses_per_s"] / b["poses_per_s_fp32"])  # fp32 sampling, same H, K
    assert r["export"] == {"skipped": "--no-export"}
    p = r["temporal"]
    assert (p["predictor"], p["receptive_field"], p["causal"], p["H"], p["frames"]) == ("tcn", 27, False, 1, 16)
    assert p["refiner_window"] == 27  # the refiner reads the same windows, as experiment=cmu_temporal
    assert all(_positive(p[k]) for k in ("frames_per_s", "lifter_frames_per_s", "refiner_frames_per_s"))
    assert r["targets"]["temporal_frames_per_s"]["achieved"] == p["frames_per_s"]
    c = r["contended"]
    assert c["threads"]["one_thread"] == 1 and all(_positive(c[k + "_per_s"]) for k in c["threads"])
    assert r["targets"]["export_max_abs_diff_mm"]["met"] is None  # not measured, so neither met nor missed


def test_quick_run_identities(quick_result: dict) -> None:
    r = quick_result
    fp32 = r["machine"]["fp32_matmul_gflops"]
    for s in r["sampling"] + r["scaling"]:
        assert s["fraction_of_fp32_matmul"] == pytest.approx(s["gflops"] / fp32)
        assert s["gflops"] == pytest.approx(s["poses_per_s"] * s["mflop_per_pose"] / 1e3)
    # docs/method.md#cost: per pose, 2 predictor passes + 2 H K refiner passes (flip TTA in every step), less the
    # conditioning shared by the H hypotheses of a pass. By hand (conf/refiner/sgct_prm.yaml: 5 layers,
    # C = 96, 17 joints): per row, the modulation GEMMs 5 * 17 * 96 * 6C * 2, the time MLP (C*2C + 2C*C) * 2,
    # the 2D ChebConv (2 -> C, 3 terms) 17 * 2 * C * 2 * 3 + its joint mixing 2 * 17 * 17 * 2 * 2.
    C = 96
    cond = 5 * 17 * C * 6 * C * 2 + (C * 2 * C + 2 * C * C) * 2 + 17 * 2 * C * 2 * 3 + 2 * 17 * 17 * 2 * 2
    ref = r["refiner"]["mflop_per_pose"]
    base = r["sampling"][0]
    # Per-call constants (the predictor's graph normalisation, ~0.2 MFLOP) vanish in the 1024-row pass counts.
    offset = base["dense_mflop_per_pose"] - base["mflop_per_pose"]
    assert abs(offset) < 0.5
    for s in r["sampling"] + r["scaling"]:
        dense = 2 * r["predictor"]["mflop_per_pose"] + 2 * s["H"] * s["K"] * ref
        assert s["dense_mflop_per_pose"] == pytest.approx(dense)
        shared = 2 * s["K"] * (s["H"] - 1) * cond / 1e6  # computed once per pass instead of H times
        assert s["dense_mflop_per_pose"] - s["mflop_per_pose"] - offset == pytest.approx(shared, rel=1e-6, abs=1e-3)
    assert base["mflop_per_pose"] == pytest.approx(2 * r["predictor"]["mflop_per_pose"] + 2 * ref, rel=0.01)
    # The naive path conditions every hypothesis: the dense arithmetic.
    naive_row = next(s for s in r["sampling"] if (s["H"], s["K"]) == (10, 1))
    assert r["naive"]["mflop_per_pose"] == pytest.approx(naive_row["dense_mflop_per_pose"], rel=1e-3)
    assert r["speedup_vs_naive"] == pytest.approx(r["naive"]["batched_poses_per_s"] / r["naive"]["poses_per_s"])
    for s in r["scaling"]:
        assert s["poses_x_HK_per_s"] == pytest.approx(s["poses_per_s"] * s["H"] * s["K"])
    assert [(s["H"] * s["K"]) / (r["scaling"][0]["H"] * r["scaling"][0]["K"]) for s in r["scaling"]] == [1, 4, 4]


def test_comparisons_on_hand_made_numbers() -> None:
    result = {
        "machine": {"fp32_matmul_gflops": 100.0, "bf16_matmul_gflops": None},
        "sampling": [{"H": 10, "K": 10, "batch": 512, "precision": "fp32", "poses_per_s": 9.6, "gflops": 50.0}],
        "scaling": [],
        "refiner": {"batch": 1024, "poses_per_s": 2200.0, "gflops": 40.0, "mflop_per_pose": 20.0},
        # not the public code's batch 1024
        "predictor": {"batch": 256, "poses_per_s": 900.0, "gflops": 60.0, "mflop_per_pose": 50.0},
        "training": {"batch": 512, "samples_per_s": 800.0, "gflops": 30.0},
        "naive": {"H": 10, "K": 10, "poses_per_s": 4.8, "batched_poses_per_s": 9.6},
        "bf16": None,
    }
    add_comparisons(result)
    # The public code: H=10,K=10 4.8 poses/s, training 250 samples/s, one refiner pass 1,100 poses/s.
    assert result["ratios_vs_public_code"] == pytest.approx({"sampling_H10_K10": 2.0, "training": 3.2,
                                                             "refiner_pass": 2.0})
    assert result["sampling"][0]["fraction_of_fp32_matmul"] == pytest.approx(0.5)
    assert result["refiner"]["fraction_of_fp32_matmul"] == pytest.approx(0.4)
    assert result["speedup_vs_naive"] == pytest.approx(2.0)
    targets = result["targets"]
    assert targets["sampling_H10_K10"]["target"] == pytest.approx(14.4) and not targets["sampling_H10_K10"]["met"]
    assert targets["refiner_fraction_of_fp32_matmul"]["met"] and targets["training"]["met"]
    # dense: 9.6 poses/s x (2 x 50 + 2 x 10 x 10 x 20 MFLOP) = 39.36 GFLOP/s of 100
    dense = targets["sampling_H10_K10_dense_fraction_of_fp32_matmul"]
    assert dense["achieved"] == pytest.approx(0.3936) and dense["met"]
    # Round 2: 50 GFLOP/s of 100 is exactly the 0.5 target; rows that were not measured are "not measured".
    assert targets["sampling_H10_K10_fraction_of_fp32_matmul"]["met"] and targets["training_round2"]["met"] is False
    assert targets["bf16_speedup"]["met"] is None and targets["eval_vs_sampling"]["met"] is None


def test_round2_targets_compare_in_the_stated_direction() -> None:
    base = {"machine": {"fp32_matmul_gflops": 100.0, "bf16_matmul_gflops": 600.0},
            "sampling": [{"H": 10, "K": 10, "batch": 512, "precision": "fp32", "poses_per_s": 8.0, "gflops": 40.0},
                         {"H": 10, "K": 10, "batch": 512, "precision": "fp32", "compile": True, "poses_per_s": 11.0,
                          "gflops": 55.0}],
            "scaling": [], "refiner": {"batch": 1024, "poses_per_s": 1.0, "gflops": 1.0, "mflop_per_pose": 1.0},
            "predictor": {"batch": 1024, "poses_per_s": 1.0, "gflops": 1.0, "mflop_per_pose": 1.0},
            "training": {"batch": 512, "samples_per_s": 1600.0, "gflops": 1.0},
            "naive": {"poses_per_s": 1.0, "batched_poses_per_s": 1.0},
            "bf16": {"speedup": 2.5, "delta_mm": -0.3, "gflops": 60.0}, "eval": {"vs_sampling": 0.7},
            "export": {"max_abs_diff_mm": 2.5e-4}}
    add_comparisons(base)
    t = base["targets"]
    # the compiled row (0.55) is the faster fp32 row; the eager one (0.40) alone would miss the target
    assert t["sampling_H10_K10_fraction_of_fp32_matmul"]["achieved"] == pytest.approx(0.55)
    assert t["sampling_H10_K10_fraction_of_fp32_matmul"]["row"] == "compiled"
    assert base["ratios_vs_public_code"]["sampling_H10_K10"] == pytest.approx(8.0 / 4.8)  # eager row only
    assert t["bf16_speedup"]["met"] and not t["bf16_abs_delta_mm"]["met"]  # |-0.3| > 0.2
    assert not t["eval_vs_sampling"]["met"]  # 0.7 < 1 / 1.3 = 0.769
    assert t["export_max_abs_diff_mm"]["met"] and t["training_round2"]["met"]


def test_report_names_every_measurement(quick_result: dict) -> None:
    text = format_report(quick_result)
    for label in ("sampling H=10 K=10 B=4 flip fp32", "training B=32", "refiner pass sgct_prm", "predictor dcgct",
                  "naive refine_naive H=10 K=1", "scaling (batch 1)", "bf16 sampling H=2 K=2", "eval test loop H=2 K=2",
                  "export: --no-export", "temporal (predict.py, tcn receptive field 27", "beside a busy", "peak memory",
                  "top ops of one refiner pass"):
        assert label in text


def test_data_choice_follows_the_checkpoints_dataset() -> None:
    from drpose.bench.build import data_choice

    cmu = {"_target_": "drpose.data.cmu.CMUDataModule", "keypoints": "gt"}
    assert data_choice("auto", cmu) == ("cmu", {"keypoints": "gt"})  # its test poses and its 2D source
    assert data_choice("auto", {"_target_": "drpose.data.synthetic.SyntheticDataModule"}) == ("synthetic", {})
    assert data_choice("auto", {}) == ("synthetic", {})  # random weights
    assert data_choice("synthetic", cmu) == ("synthetic", {})
    assert data_choice("cmu", {}) == ("cmu", {})  # the cmu option's own 2D source
