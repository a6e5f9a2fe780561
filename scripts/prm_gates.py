"""What the PRM gate does on seen and unseen people: its values, and the MPJPE with the gate as learned, opened
(s = 1: the SGCT's pose alone) and closed (s = 0: the frozen predictor's pose) on the same rows (diagnostic).

    python scripts/prm_gates.py <refiner.ckpt> [--splits val test] [--every 4] [--out gates.json]

The PRM (paper Sec. 3.3, Eq. 9) blends the SGCT's output y_mid and the initial pose y_bar per joint and
coordinate, ``s * y_mid + (1 - s) * y_bar`` with s = MLP([y_mid, y_bar]); ``prm_gate=xy`` gates x and y. Here
the sampler runs as the checkpoint's model selection does (H=1, K=1, flip TTA, its seed), every ``--every``-th
row of each split of the checkpoint's own data config (``train``: its training rows, unaugmented), and a forward
hook on the PRM records s (or replaces it). MPJPE and the mean absolute error per camera axis (x, y in the image
plane, z the depth) are frame-wise, root-relative, in mm; with ``--every 1`` the learned gate's test figure is eval.py's
``p_agg/mpjpe_framewise`` at H=1, K=1. The test figures describe the model; nothing is chosen on them.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import torch
from hydra.utils import instantiate

from drpose.lit.loading import load_drpose

GATES = ("learned", "open", "closed")  # s as the PRM computes it, s = 1, s = 0


def split_rows(dm, split: str, every: int) -> dict[str, torch.Tensor]:
    tensors = dm.dataset(split).tensors
    return {k: tensors[k][::every] for k in ("pose_2d", "pose_3d", "index")}


def errors_mm(pose: torch.Tensor, gt: torch.Tensor) -> dict[str, float]:
    """MPJPE and the mean absolute error of each camera axis (x, y in the image plane, z the depth), mm."""
    diff = (pose - pose[:, :1]) - (gt - gt[:, :1])  # root-relative, as the metrics
    return {"mpjpe": round(float(diff.norm(dim=-1).mean()) * 1e3, 2),
            **{f"abs_{a}": round(float(diff[..., i].abs().mean()) * 1e3, 2) for i, a in enumerate("xyz")}}


def run_split(module, rows: dict[str, torch.Tensor], gate: str, batch: int = 1024) -> tuple[dict, torch.Tensor]:
    """Frame-wise errors (mm) of H=1, K=1 with the gate ``gate``, and the learned gate values seen (N', 17, g)."""
    seen: list[torch.Tensor] = []

    def hook(_module, _inputs, s):
        seen.append(s.detach().view(len(s), 17, -1))
        return {"learned": s, "open": torch.ones_like(s), "closed": torch.zeros_like(s)}[gate]

    handle = module.refiner.prm.register_forward_hook(hook)
    poses = []
    try:
        with torch.inference_mode():
            for start in range(0, len(rows["pose_2d"]), batch):
                part = {k: v[start:start + batch] for k, v in rows.items()}
                cond = module.conditioning(part["pose_2d"])
                hyps, _ = module.hypotheses(part, cond.y_bar, cond.y_bar_flipped, H=1, K=1)  # (B, 1, 17, 3)
                poses.append(hyps[:, 0])
    finally:
        handle.remove()
    return errors_mm(torch.cat(poses), rows["pose_3d"]), torch.cat(seen)


def gate_summary(s: torch.Tensor, coords: str) -> dict[str, object]:
    q = torch.quantile(s.flatten().double(), torch.tensor([0.05, 0.5, 0.95], dtype=torch.float64))
    return {"mean": float(s.mean()), "p05_p50_p95": [float(v) for v in q],
            "mean_per_coordinate": dict(zip(coords, (float(v) for v in s.mean((0, 1))))),
            "mean_per_joint": [round(float(v), 4) for v in s.mean((0, 2))],
            "share_above_0.9": float((s > 0.9).double().mean()), "share_below_0.1": float((s < 0.1).double().mean())}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.strip().splitlines()[0])
    p.add_argument("ckpt", type=Path)
    p.add_argument("--splits", nargs="+", default=["val", "test"])
    p.add_argument("--every", type=int, default=4, help="every n-th row of each split (1: all)")
    p.add_argument("--out", type=Path, default=None)
    args = p.parse_args()
    module, stored = load_drpose(args.ckpt)
    module.eval()
    if getattr(module.refiner, "prm", None) is None:
        raise SystemExit(f"{args.ckpt}: its refiner has no PRM gate")
    coords = "xy" if module.refiner.prm_gate == "xy" else "xyz"
    dm = instantiate(stored["data"])
    dm.setup()
    result: dict[str, object] = {"ckpt": str(args.ckpt), "every": args.every, "sampler": "H=1, K=1, flip TTA",
                                 "errors": "frame-wise, root-relative, mm", "gated": coords}
    for split in args.splits:
        rows = split_rows(dm, split, args.every)
        entry: dict[str, object] = {"rows": len(rows["pose_2d"])}
        with torch.inference_mode():
            initial = torch.cat([module.initial(rows["pose_2d"][i:i + 4096])
                                 for i in range(0, len(rows["pose_2d"]), 4096)])
        entry["initial"] = errors_mm(initial, rows["pose_3d"])
        for gate in GATES:
            entry[f"gate_{gate}"], seen = run_split(module, rows, gate)
            if gate == "learned":
                entry["gate"] = gate_summary(seen, coords)
        result[split] = entry
        print(split, {k: v for k, v in entry.items() if k != "gate"}, "gate mean", round(entry["gate"]["mean"], 3))
    if args.out is not None:
        args.out.write_text(json.dumps(result, indent=1) + "\n")


if __name__ == "__main__":
    main()
