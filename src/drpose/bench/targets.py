"""What the measurements are compared with: the public code's rates (docs/benchmarks.md) and the targets."""

from __future__ import annotations

from typing import Any

# docs/method.md#the-published-code-as-reference: the public code on this kind of machine (2 CPU cores, fp32, 2 threads, flip TTA on), as
# (rate, batch); DC-GCT is quoted as 1,000-1,300 poses/s, the middle is used. Ratios need the same batch.
PUBLIC_CODE = {
    "sampling_H1_K1": (300.0, 512), "sampling_H10_K1": (45.0, 512), "sampling_H1_K10": (57.0, 512),
    "sampling_H10_K10": (4.8, 512), "training": (250.0, 512), "refiner_pass": (1100.0, 1024),
    "predictor": (1150.0, 1024),
}
# Round 1: sampling H=10, K=10 at >= 3x the public code, the refiner at >= 35% of the fp32 matmul rate, refiner
# training at >= 750 samples/s. "Refiner at 35%" is checked twice: one plain refiner pass, and the H=10, K=10
# sampler in dense FLOPs. Round 2 (issue 14): H=10, K=10 fp32 at >= 50% of the matmul rate in FLOPs done (the
# faster of eager and compiled), bf16 >= 2x the fp32 reference (eager) with |MPJPE change| <= 0.2 mm, training
# >= 1,500 samples/s, eval.py's test loop within 1.3x of the sampler, the exported sampler equal to eager.
# Issue 25: predict.py with a temporal checkpoint (TCN, receptive field 27, + the refiner at H=1) at >= 50 frames/s
# on 2 cores.
# name -> (target, "min" if the achieved value must be at least the target, "max" if at most).
TARGETS = {"sampling_H10_K10": (3 * PUBLIC_CODE["sampling_H10_K10"][0], "min"),
           "refiner_fraction_of_fp32_matmul": (0.35, "min"),
           "sampling_H10_K10_dense_fraction_of_fp32_matmul": (0.35, "min"), "training": (750.0, "min"),
           "sampling_H10_K10_fraction_of_fp32_matmul": (0.5, "min"), "bf16_speedup": (2.0, "min"),
           "bf16_abs_delta_mm": (0.2, "max"), "training_round2": (1500.0, "min"),
           "eval_vs_sampling": (1 / 1.3, "min"), "export_max_abs_diff_mm": (1e-3, "max"),
           "temporal_frames_per_s": (50.0, "min")}


def add_comparisons(result: dict[str, Any]) -> None:
    """Fractions of the matmul rates, ratios to the public code, batched vs naive, targets."""
    fp32, bf16 = result["machine"]["fp32_matmul_gflops"], result["machine"]["bf16_matmul_gflops"]
    rows = result["sampling"] + result["scaling"] + [result["refiner"], result["predictor"], result["training"]]
    for row in rows:
        row["fraction_of_fp32_matmul"] = row["gflops"] / fp32
    if result["bf16"] and bf16:
        result["bf16"]["fraction_of_bf16_matmul"] = result["bf16"]["gflops"] / bf16
    ours = {f"sampling_H{r['H']}_K{r['K']}": r for r in result["sampling"]
            if r["precision"] == "fp32" and not r.get("compile")}  # the public code's comparison: eager rows
    ours.update(training=result["training"], refiner_pass=result["refiner"], predictor=result["predictor"])
    rate = lambda row: row.get("poses_per_s", row.get("samples_per_s"))  # noqa: E731
    result["ratios_vs_public_code"] = {k: rate(ours[k]) / v for k, (v, batch) in PUBLIC_CODE.items()
                                       if k in ours and ours[k]["batch"] == batch}
    # Dense FLOPs: what the sampling rows would cost with the conditioning computed for every hypothesis
    # (2 predictor passes + 2 H K refiner passes per pose, docs/method.md#cost), the work the public code does per pose.
    per_pass = {"predictor": result["predictor"]["mflop_per_pose"], "refiner": result["refiner"]["mflop_per_pose"]}
    for row in result["sampling"] + result["scaling"]:
        row["dense_mflop_per_pose"] = 2 * per_pass["predictor"] + 2 * row["H"] * row["K"] * per_pass["refiner"]
        row["dense_fraction_of_fp32_matmul"] = row["poses_per_s"] * row["dense_mflop_per_pose"] / 1e3 / fp32
    naive = result["naive"]
    result["speedup_vs_naive"] = naive["batched_poses_per_s"] / naive["poses_per_s"]
    h10k10 = [r for r in result["sampling"] if (r["H"], r["K"], r["precision"]) == (10, 10, "fp32")]
    best = max(h10k10, key=lambda r: r["fraction_of_fp32_matmul"]) if h10k10 else None
    bf16, export = result.get("bf16"), result.get("export") or {}
    achieved = {"sampling_H10_K10": rate(ours["sampling_H10_K10"]), "training": rate(ours["training"]),
                "refiner_fraction_of_fp32_matmul": result["refiner"]["fraction_of_fp32_matmul"],
                "sampling_H10_K10_dense_fraction_of_fp32_matmul":
                    ours["sampling_H10_K10"]["dense_fraction_of_fp32_matmul"],
                "sampling_H10_K10_fraction_of_fp32_matmul": best and best["fraction_of_fp32_matmul"],
                "bf16_speedup": bf16 and bf16["speedup"], "bf16_abs_delta_mm": bf16 and abs(bf16["delta_mm"]),
                "training_round2": rate(ours["training"]),
                "eval_vs_sampling": result["eval"]["vs_sampling"] if result.get("eval") else None,
                "export_max_abs_diff_mm": export.get("max_abs_diff_mm"),
                "temporal_frames_per_s": result["temporal"]["frames_per_s"] if result.get("temporal") else None}
    result["targets"] = {}
    for k, (target, sense) in TARGETS.items():
        got = achieved[k]
        met = None if got is None else (got >= target if sense == "min" else got <= target)
        result["targets"][k] = {"target": target, "achieved": got, "sense": sense, "met": met}
    if best is not None:
        result["targets"]["sampling_H10_K10_fraction_of_fp32_matmul"]["row"] = (
            "compiled" if best.get("compile") else "eager")
