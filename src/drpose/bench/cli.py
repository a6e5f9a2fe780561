"""``python -m drpose.bench``: the command line (flags, checks) and the entry point that writes ``bench.json``."""

from __future__ import annotations

import argparse
import logging
import os
import warnings
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import torch
from lightning.fabric.utilities.warnings import PossibleUserWarning

import drpose.bench
from drpose.bench.report import format_report
from drpose.bench.run import run
from drpose.cli.user_errors import OneLineArgumentParser
from drpose.io import atomic_write_json
from drpose.locations import conf_dir


def parse_grid(text: str) -> list[tuple[int, int]]:
    """``"200x100,10x10"`` -> ``[(200, 100), (10, 10)]`` (H hypotheses x K steps, both >= 1)."""
    pairs = []
    for item in text.split(","):
        parts = item.strip().lower().split("x")
        if len(parts) != 2 or not all(p.isdigit() and int(p) >= 1 for p in parts):
            raise ValueError(f"--grid: expected HxK pairs of positive integers like 200x100, got {item.strip()!r}")
        pairs.append((int(parts[0]), int(parts[1])))
    return pairs


def parse_args(argv: Sequence[str] | None = None) -> argparse.Namespace:
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1
    hk = lambda text: parse_grid(text)[0]  # noqa: E731
    p = OneLineArgumentParser(prog="python -m drpose.bench", description=drpose.bench.__doc__.split("\n")[0])
    p.add_argument("--device", default="cpu", help="cpu or cuda (default cpu)")
    p.add_argument("--threads", type=int, default=cores, help=f"torch threads (default: all cores, {cores})")
    p.add_argument("--out", type=Path, default=Path("bench.json"), help="result file (default bench.json)")
    p.add_argument("--quick", action="store_true", help="tiny batches, one short repeat (for tests)")
    p.add_argument("--grid", type=parse_grid, default=[], help="extra HxK rows after 1x1,10x1,1x10,10x10, e.g. 200x100")
    p.add_argument("--batch", type=int, default=None, help="sampling batch (default 512; 4 with --quick)")
    p.add_argument("--min-time", dest="min_time", type=float, default=None,
                   help="seconds of repeats per measurement after the warm-up (default 3; 0 with --quick)")
    p.add_argument("--precision", choices=("fp32", "bf16"), default="fp32", help="sampler.precision of the grid rows")
    p.add_argument("--chunk-rows", dest="chunk_rows", type=int, default=None,
                   help="sampler.chunk_rows (default: the sampler config)")
    p.add_argument("--naive", type=hk, default=(10, 1), help="HxK of the refine_naive comparison (default 10x1)")
    p.add_argument("--bf16-hk", dest="bf16_hk", type=hk, default=(10, 10),
                   help="HxK of the bf16, compiled, eval and export rows (default 10x10)")
    p.add_argument("--no-bf16", dest="no_bf16", action="store_true", help="skip the bf16 speed and MPJPE check")
    p.add_argument("--no-compile", dest="no_compile", action="store_true",
                   help="skip the torch.compile rows (sampler.compile=true; each compile takes tens of seconds)")
    p.add_argument("--no-export", dest="no_export", action="store_true", help="skip the exported (ONNX) sampler row")
    p.add_argument("--contended-hk", dest="contended_hk", type=hk, default=(10, 1),
                   help="HxK of the row timed beside a busy process (default 10x1)")
    p.add_argument("--data", choices=("auto", "synthetic", "cmu"), default="auto",
                   help="inputs: auto = the CMU test poses when --ckpt was trained on CMU, else synthetic")
    p.add_argument("--train-epochs", dest="train_epochs", type=int, default=1,
                   help="epochs of the training measurement")
    p.add_argument("--ckpt", type=Path, default=None, help="trained refiner checkpoint (default: random weights)")
    p.add_argument("--predictor", default="dcgct", help="conf/predictor/<name>.yaml without --ckpt")
    p.add_argument("--refiner", default="sgct_prm", help="conf/refiner/<name>.yaml without --ckpt")
    p.add_argument("--conf-dir", dest="conf_dir", type=Path, default=conf_dir(), help="the repository's conf/ folder")
    p.add_argument("--cache-dir", dest="cache_dir", type=Path, default=None,
                   help="synthetic data cache (default paths.cache_dir)")
    p.add_argument("--seed", type=int, default=0)
    args = p.parse_args(argv)
    checks = [(args.threads >= 1, f"--threads must be >= 1, got {args.threads}"),
              (args.batch is None or args.batch >= 1, f"--batch must be >= 1, got {args.batch}"),
              (args.train_epochs >= 1, f"--train-epochs must be >= 1, got {args.train_epochs}"),
              (args.ckpt is None or args.ckpt.is_file(), f"--ckpt {args.ckpt}: no such file"),
              ((args.conf_dir / "train.yaml").is_file(), f"--conf-dir {args.conf_dir}: no train.yaml in it"),
              ((args.conf_dir / "predictor" / f"{args.predictor}.yaml").is_file(),
               f"--predictor {args.predictor}: no {args.conf_dir / 'predictor' / args.predictor}.yaml"),
              ((args.conf_dir / "refiner" / f"{args.refiner}.yaml").is_file(),
               f"--refiner {args.refiner}: no {args.conf_dir / 'refiner' / args.refiner}.yaml"),
              (args.device in ("cpu", "cuda"), f"--device must be cpu or cuda, got {args.device!r}"),
              (args.device != "cuda" or torch.cuda.is_available(), "--device cuda: torch sees no CUDA device "
               f"(torch {torch.__version__}, CUDA build {torch.version.cuda})")]
    for ok, message in checks:
        if not ok:
            p.error(message)
    return args


def main(argv: Sequence[str] | None = None) -> dict[str, Any]:
    args = parse_args(argv)
    for name in ("lightning.pytorch", "lightning.fabric"):
        logging.getLogger(name).setLevel(logging.WARNING)
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", category=PossibleUserWarning)
        result = run(args)
    atomic_write_json(args.out, result)
    print(format_report(result))
    print(f"\nwrote {args.out}")
    return result

