"""The human-readable table of a ``bench.json`` result."""

from __future__ import annotations

from typing import Any

from drpose.bench.targets import PUBLIC_CODE


def format_report(r: dict[str, Any]) -> str:
    """The human-readable table of a bench.json result."""
    m = r["machine"]
    bf = "n/a" if m["bf16_matmul_gflops"] is None else f"{m['bf16_matmul_gflops']:.0f}"
    lines = [f"drpose bench: {m['device']} ({m['device_name']}), {m['threads']} threads, torch {m['torch']}, "
             f"load average {m['load_average_before'][0]:.1f} -> {m['load_average_after'][0]:.1f}",
             f"matmul {m['matmul_n']}^3: fp32 {m['fp32_matmul_gflops']:.0f} GFLOP/s, bf16 {bf} GFLOP/s"]
    if max(m["load_average_before"][0], m["load_average_after"][0]) > m["cpu_count"]:
        lines.append(f"note: load average above {m['cpu_count']} cores: the machine was shared, rates are below "
                     "what an idle machine gives (compare the fractions of the matmul rate)")
    lines += ["", f"{'measurement':<38}{'rate /s':>11}{'MFLOP/pose':>12}{'GFLOP/s':>9}{'of fp32 mm':>11}"
                  f"{'public':>9}{'ratio':>7}"]
    ratios = r["ratios_vs_public_code"]

    def line(label: str, row: dict[str, Any], rate: float, key: str) -> str:
        pub = f"{PUBLIC_CODE[key][0]:>9.1f}{ratios[key]:>6.2f}x" if key in ratios else f"{'':>16}"
        mflop = row.get("mflop_per_pose", row.get("mflop_per_sample"))
        frac = row["fraction_of_fp32_matmul"]
        return f"{label:<38}{rate:>11.4g}{mflop:>12.1f}{row['gflops']:>9.1f}{frac:>10.1%}{pub}"

    for s in r["sampling"]:
        how = " compiled" if s.get("compile") else ""
        lines.append(line(f"sampling H={s['H']} K={s['K']} B={s['batch']} flip {s['precision']}{how}", s,
                          s["poses_per_s"], "" if how else f"sampling_H{s['H']}_K{s['K']}"))
    t, p, f = r["training"], r["predictor"], r["refiner"]
    lines += [line(f"training B={t['batch']} (samples/s)", t, t["samples_per_s"], "training"),
              line(f"refiner pass {f['name']} B={f['batch']}", f, f["poses_per_s"], "refiner_pass"),
              line(f"predictor {p['name']} B={p['batch']}", p, p["poses_per_s"], "predictor")]
    n = r["naive"]
    lines.append(f"naive refine_naive H={n['H']} K={n['K']}: {n['poses_per_s']:.1f} poses/s against batched "
                 f"{n['batched_poses_per_s']:.1f} in alternation: batched / naive = {r['speedup_vs_naive']:.2f}x")
    lines.append("dense-equivalent (conditioning per hypothesis) fraction of fp32 matmul: " + ", ".join(
        f"H={s['H']} K={s['K']} {s['dense_fraction_of_fp32_matmul']:.1%}" for s in r["sampling"]))
    lines += ["", f"scaling (batch {r['scaling'][0]['batch']}): {'H':>4}{'K':>4}{'poses/s':>10}{'poses*H*K/s':>13}"
                  f"{'peak MB':>9}"]
    for s in r["scaling"]:
        peak = "n/a" if s["peak_memory_mb"] is None else f"{s['peak_memory_mb']:.0f}"
        lines.append(f"{'':<20}{s['H']:>4}{s['K']:>4}{s['poses_per_s']:>10.1f}{s['poses_x_HK_per_s']:>13.0f}{peak:>9}")
    if r["bf16"]:
        b = r["bf16"]
        lines += ["", f"bf16 sampling H={b['H']} K={b['K']}{' compiled' if b['compile'] else ''}: "
                  f"{b['poses_per_s']:.1f} poses/s ({b['speedup']:.2f}x fp32 eager); MPJPE on {b['poses']}: "
                  f"fp32 {b['mpjpe_fp32']:.3f} mm, bf16 {b['mpjpe_bf16']:.3f} mm, delta {b['delta_mm']:+.3f} mm"]
    if r.get("eval"):
        e = r["eval"]
        lines.append(f"eval test loop H={e['H']} K={e['K']}: {e['poses_per_s']:.1f} poses/s over {e['poses']} poses "
                     f"= {e['vs_sampling']:.2f} of the sampling row")
    x = r.get("export") or {}
    lines.append(f"export: {x['skipped']}" if "skipped" in x else
                 f"export (ONNX, {x['runtime']}) H={x['H']} K={x['K']} B={x['batch']}: {x['poses_per_s']:.1f} poses/s, "
                 f"eager {x['eager_poses_per_s']:.1f} ({x['speedup_vs_eager']:.2f}x), max |diff| "
                 f"{x['max_abs_diff_mm']:.1e} mm")
    if r.get("temporal"):
        p = r["temporal"]
        window = f" on {p['refiner_window']} frames" if p.get("refiner_window", 1) > 1 else ""
        lines.append(f"temporal (predict.py, {p['predictor']} receptive field {p['receptive_field']} + {p['refiner']}{window} "
                     f"H={p['H']} K={p['K']}, {p['frames']} frames, {p['threads']} thr): {p['frames_per_s']:.1f} "
                     f"frames/s (lifter {p['lifter_frames_per_s']:.1f}, refiner {p['refiner_frames_per_s']:.1f})")
    if r.get("contended"):
        c = r["contended"]
        lines.append(f"beside a busy {c['busy_process_threads']}-thread process, H={c['H']} K={c['K']}: "
                     + ", ".join(f"{k} ({c['threads'][k]} thr) {c[k + '_per_s']:.1f}/s" for k in c["threads"]))
    lines += ["", f"peak memory {r['peak_memory_mb']:.0f} MB", "targets: " + ", ".join(
        f"{k} {'n/a' if v['achieved'] is None else format(v['achieved'], '.3g')} vs {v['target']:.3g} "
        f"({'not measured' if v['met'] is None else 'met' if v['met'] else 'NOT met'})"
        for k, v in r["targets"].items()), "", "top ops of one refiner pass:"]
    lines += [f"  {e['op']:<52}{e['self_ms']:>9.1f} ms{e['share']:>7.1%}{e['calls']:>6}" for e in r["refiner_profile"]]
    return "\n".join(lines)
