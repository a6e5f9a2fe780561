"""Test-time evaluation as a Lightning callback: every metric of the evaluation protocol over the evaluated
split (:class:`drpose.evaluation.evaluator.PoseEvaluator`) and the pose figures of a few fixed rows.

The LightningModule's ``test_step`` only predicts (initial pose, hypotheses, steps); this callback scores
what it returns, so the module holds no evaluation state and nothing is set on it from outside.
"""

from __future__ import annotations

import logging
from pathlib import Path
from typing import Any

import lightning as L
import torch

from drpose.evaluation.evaluator import PoseEvaluator
from drpose.metrics.pose_error import distributed_padding_mask
from drpose.threads import retune

log = logging.getLogger("drpose")


class PoseEvaluation(L.Callback):
    """Scores the test pass over ``datamodule``'s ``split`` (test, or val); after it, :attr:`evaluator` holds the
    metrics and :attr:`results` = ``evaluator.compute()`` (flat results, per-action rows).

    ``figures`` > 0: that many evenly spaced rows are kept (initial, hypotheses, J-Agg, ground truth) and, on
    global rank zero, plotted into ``folder`` in the style of the paper's Figure 5 (and logged to the loggers
    that take images).
    """

    def __init__(self, datamodule: Any, split: str = "test", figures: int = 0, folder: str | Path | None = None,
                 loggers: list[Any] | tuple[Any, ...] = ()) -> None:
        if figures > 0 and folder is None:
            raise ValueError("PoseEvaluation: figures > 0 needs a folder to write them into")
        self.dataset = datamodule.evaluation_dataset(split)
        self.batch_size = datamodule.eval_batch_size
        self.plain_average = datamodule.plain_average
        self.figures, self.folder, self.loggers = int(figures), None if folder is None else Path(folder), list(loggers)
        self.evaluator: PoseEvaluator | None = None
        self.results: tuple[dict[str, Any], list[dict[str, Any]]] | None = None
        self.figure_rows: set[int] = set()
        self.figure_samples: list[dict[str, Any]] = []

    def on_test_start(self, trainer: L.Trainer, pl_module: L.LightningModule) -> None:
        arrays = self.dataset.arrays
        refined = pl_module.refiner is not None
        k = int(pl_module.sampler["K"]) if refined and pl_module.sampler.get("return_steps", False) else 0
        kw = {} if refined else {"modes": ()}
        self.evaluator = PoseEvaluator(arrays.action_names, arrays.scene_names, num_steps=k,
                                       plain_average=self.plain_average, **kw).to(pl_module.device)
        self.results = None
        self.figure_rows = set()
        if self.figures > 0:
            self.figure_rows = set(torch.linspace(0, self.dataset.n - 1, self.figures).round().long().tolist())
        self.figure_samples = []

    def on_test_batch_start(self, trainer: L.Trainer, pl_module: L.LightningModule, batch: Any, batch_idx: int,
                            dataloader_idx: int = 0) -> None:
        changed = retune()  # threads=auto: the cores other processes left free (drpose.threads)
        if changed is not None:
            log.info("threads=auto: now %d torch threads (the cores other processes leave free)", changed)

    def on_test_batch_end(self, trainer: L.Trainer, pl_module: L.LightningModule, outputs: dict[str, Any],
                          batch: dict[str, torch.Tensor], batch_idx: int, dataloader_idx: int = 0) -> None:
        initial, hyps, steps, flip_gap = (outputs[k] for k in ("initial", "hypotheses", "steps", "flip_gap"))
        if trainer.world_size > 1:  # drop the rows DistributedSampler repeated as padding
            keep = distributed_padding_mask(self.dataset.n, trainer.world_size, trainer.global_rank,
                                            batch_idx * self.batch_size, len(initial), device=initial.device)
            batch = {k: v[keep] for k, v in batch.items()}
            initial, flip_gap = initial[keep], flip_gap[keep]
            hyps = None if hyps is None else hyps[keep]
            steps = None if steps is None else steps[keep]
        self.evaluator.update(batch, initial, hyps, steps, flip_gap)
        self._keep_figure_samples(batch, initial, hyps)

    def on_test_end(self, trainer: L.Trainer, pl_module: L.LightningModule) -> None:
        self.results = self.evaluator.compute()  # every rank: the metrics synchronise
        if trainer.is_global_zero and self.figure_samples:
            save_figures(self.figure_samples, self.folder, self.loggers)

    def _keep_figure_samples(self, batch: dict[str, torch.Tensor], initial: torch.Tensor,
                             hyps: torch.Tensor | None) -> None:
        if not self.figure_rows:
            return
        for i, row in enumerate(batch["index"].tolist()):
            if row in self.figure_rows:
                sample = {"row": row, "initial": initial[i].cpu(), "ground_truth": batch["pose_3d"][i].cpu()}
                if hyps is not None:
                    sample["hypotheses"] = hyps[i].cpu()
                    one = {k: v[i : i + 1] for k, v in batch.items()}
                    sample["refined"] = self.evaluator.reduce(hyps[i : i + 1], one, ("j_agg",))["j_agg"][0].cpu()
                self.figure_samples.append(sample)


def save_figures(samples: list[dict[str, Any]], folder: Path, loggers: list[Any]) -> None:
    """Figure-5-style plots of the fixed figure samples (and to W&B when enabled)."""
    from drpose.vis import poses as vis

    folder.mkdir(parents=True, exist_ok=True)
    for s in samples:
        path = folder / f"sample_{s['row']:06d}.png"
        vis.plot_poses_3d(
            initial=s["initial"].numpy(), refined=s["refined"].numpy() if "refined" in s else None,
            hypotheses=s["hypotheses"].numpy() if "hypotheses" in s else None,
            ground_truth=s["ground_truth"].numpy(), title=f"test row {s['row']}", path=path,
        )
        for lg in loggers:
            if hasattr(lg, "log_image"):
                lg.log_image(key="test/poses", images=[str(path)], caption=[path.stem])
