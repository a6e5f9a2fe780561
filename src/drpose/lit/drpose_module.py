"""Stage 2 and evaluation: a frozen initial predictor and the trainable diffusion refiner
(docs/method.md#training, docs/method.md#diffusion)."""

from __future__ import annotations

from typing import Any

import lightning as L
import torch
from torchmetrics import MeanMetric

from drpose.diffusion.reduction import average
from drpose.diffusion.refine import refine
from drpose.diffusion.schedule import create_diffusion
from drpose.evaluator import PoseEvaluator
from drpose.geometry.skeleton import flip_pose
from drpose.lit.common import LOSSES, build_optimizer, predict_dataset, predict_with_flip
from drpose.lit.predictor_module import predictor_from_cfg
from drpose.metrics.functional import mpjpe
from drpose.metrics.pose_error import distributed_padding_mask
from drpose.models.registry import build_refiner

NO_REFINER = "none"


def refiner_from_cfg(rcfg: dict[str, Any]) -> torch.nn.Module | None:
    """Build the refiner named in a ``refiner`` config group (None for ``refiner=none``)."""
    if rcfg["name"] == NO_REFINER:
        return None
    return build_refiner(rcfg["name"], **{k: v for k, v in rcfg.items() if k != "name"})


def sampler_kwargs(scfg: dict[str, Any]) -> dict[str, Any]:
    """Keyword arguments of :func:`drpose.diffusion.refine.refine` from a ``sampler`` config."""
    keys = ("method", "H", "K", "eta", "flip", "seed", "chunk_rows", "precision")
    return {k: scfg[k] for k in keys if k in scfg}


class DRPoseModule(L.LightningModule):
    """Frozen predictor (always eval mode, no gradients, outputs cached per split) + refiner."""

    def __init__(self, cfg: dict[str, Any]) -> None:
        super().__init__()
        self.save_hyperparameters({"cfg": cfg, "kind": "drpose"})
        self.cfg = cfg
        self.predictor = predictor_from_cfg(cfg["predictor"])
        self.predictor.requires_grad_(False)
        self.refiner = refiner_from_cfg(cfg["refiner"])
        self.diffusion = create_diffusion(**cfg["diffusion"])
        self.loss_fn = LOSSES[cfg["stages"]["refiner"]["loss"]]
        self.val_mpjpe = MeanMetric()
        self.val_initial = MeanMetric()
        self.evaluator: PoseEvaluator | None = None
        self.figure_rows: set[int] = set()
        self.figure_samples: list[dict[str, torch.Tensor]] = []
        self.test_sampler = dict(cfg["sampler"])
        self.per_step = False

    # The official code leaves the frozen predictor in train mode (dropout, DropPath and BatchNorm statistics
    # keep changing; docs/method.md#fixes-to-the-published-code): here it is in eval mode whatever the
    # module's mode.
    def train(self, mode: bool = True) -> "DRPoseModule":
        super().train(mode)
        self.predictor.eval()
        return self

    def initial(self, x: torch.Tensor) -> torch.Tensor:
        """The frozen predictor's pose with flip TTA (B, 17, 3)."""
        with torch.no_grad():
            return predict_with_flip(self.predictor, x, flip=True)

    def hypotheses(self, batch: dict[str, torch.Tensor], initial: torch.Tensor, **kw: Any):
        """H refined hypotheses (B, H, 17, 3) with the root joint at zero (and every step if asked)."""
        scfg = {**self.test_sampler, **kw}
        return_steps = scfg.pop("return_steps", False)
        out = refine(
            self.refiner, batch["pose_2d"], initial, self.diffusion, sample_ids=batch["index"],
            return_steps=return_steps, **sampler_kwargs(scfg),
        )
        hyps, steps = out if return_steps else (out, None)
        hyps = hyps - hyps[..., :1, :]
        if steps is not None:
            steps = steps - steps[..., :1, :]
        return hyps, steps

    # ---- stage 2 training -------------------------------------------------------------------------
    def on_fit_start(self) -> None:
        """Cache the frozen predictor's outputs once per split (it is deterministic in eval mode)."""
        dm = self.trainer.datamodule
        for split in [s for s in ("train", "val") if dm.has_split(s)]:
            ds = dm.dataset(split)
            n = ds.n
            init = predict_dataset(self.predictor, ds.tensors["pose_2d"][:n])  # (N, 17, 3)
            if len(ds) == 2 * n:  # rows N..2N-1 are the mirrored copies
                init = torch.cat([init, flip_pose(init)])
            ds.set_cache("initial", init)

    def training_step(self, batch: dict[str, torch.Tensor], batch_idx: int) -> torch.Tensor:
        y0, y_bar, x = batch["pose_3d"], batch["initial"], batch["pose_2d"]
        t = self.diffusion.sample_timesteps(len(y0), device=y0.device)  # (B,) per-sample timesteps
        y_t = self.diffusion.q_sample(y0, t, torch.randn_like(y0))  # forward process
        y0_hat = self.refiner(y_t, y_bar, x, t)  # x0-prediction
        loss = self.loss_fn(y0_hat, y0)  # weighted MPJPE on y0_hat only
        self.log("train/loss", loss, prog_bar=True, on_step=True, on_epoch=True, batch_size=len(y0))
        return loss

    def validation_step(self, batch: dict[str, torch.Tensor], batch_idx: int) -> None:
        st = self.cfg["stages"]["refiner"]
        hyps, _ = self.hypotheses(batch, batch["initial"], H=st["val_H"], K=st["val_K"])
        self.val_mpjpe.update(mpjpe(average(hyps), batch["pose_3d"]) * 1000.0)
        self.val_initial.update(mpjpe(batch["initial"], batch["pose_3d"]) * 1000.0)

    def on_validation_epoch_end(self) -> None:
        self.log("val/mpjpe", self.val_mpjpe.compute(), prog_bar=True)
        self.log("val/initial_mpjpe", self.val_initial.compute())
        self.val_mpjpe.reset()
        self.val_initial.reset()

    def configure_optimizers(self) -> dict[str, Any]:
        opt, sched = build_optimizer(self.refiner.parameters(), self.cfg["optim"])
        return {"optimizer": opt, "lr_scheduler": {"scheduler": sched, "interval": "epoch"}}

    # ---- evaluation -------------------------------------------------------------------------------
    def on_test_start(self) -> None:
        ds = self.trainer.datamodule.evaluation_dataset()
        arrays = ds.arrays
        k = int(self.test_sampler["K"]) if self.per_step and self.refiner is not None else 0
        modes = () if self.refiner is None else None
        kw = {} if modes is None else {"modes": modes}
        self.evaluator = PoseEvaluator(arrays.action_names, arrays.scene_names, num_steps=k, **kw).to(self.device)
        n_fig = int(self.cfg.get("eval", {}).get("figures", 0))
        if n_fig > 0:
            self.figure_rows = set(torch.linspace(0, ds.n - 1, n_fig).round().long().tolist())
        self.figure_samples = []

    def test_step(self, batch: dict[str, torch.Tensor], batch_idx: int) -> None:
        initial = self.initial(batch["pose_2d"])
        hyps = steps = None
        if self.refiner is not None:
            hyps, steps = self.hypotheses(batch, initial, return_steps=self.per_step)
        if self.trainer.world_size > 1:  # drop the rows DistributedSampler repeated as padding
            keep = distributed_padding_mask(
                self.trainer.datamodule.evaluation_dataset().n, self.trainer.world_size, self.trainer.global_rank,
                batch_idx * self.trainer.datamodule.eval_batch_size, len(initial), device=initial.device,
            )
            batch = {k: v[keep] for k, v in batch.items()}
            initial = initial[keep]
            hyps = None if hyps is None else hyps[keep]
            steps = None if steps is None else steps[keep]
        self.evaluator.update(batch, initial, hyps, steps)
        self._keep_figure_samples(batch, initial, hyps)

    def _keep_figure_samples(self, batch, initial, hyps) -> None:
        if not self.figure_rows:
            return
        for i, row in enumerate(batch["index"].tolist()):
            if row in self.figure_rows:
                sample = {"row": row, "initial": initial[i].cpu(), "ground_truth": batch["pose_3d"][i].cpu()}
                if hyps is not None:
                    sample["hypotheses"] = hyps[i].cpu()
                    sample["refined"] = self.evaluator.reduce(hyps[i : i + 1], {k: v[i : i + 1] for k, v in batch.items()}, ("j_agg",))["j_agg"][0].cpu()
                self.figure_samples.append(sample)
