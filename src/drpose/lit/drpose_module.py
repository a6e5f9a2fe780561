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
from drpose.lit.common import (
    CONDITION_OF_OLD_CHECKPOINTS,
    LOSSES,
    build_optimizer,
    check_condition,
    conditioning,
    flip_mean,
    predict_dataset,
    predictor_passes,
)
from drpose.lit.predictor_module import predictor_from_cfg
from drpose.metrics.functional import mpjpe
from drpose.metrics.pose_error import distributed_padding_mask
from drpose.models.layers import zero_root
from drpose.models.registry import build_refiner

NO_REFINER = "none"
# Keys of a refiner config that are not constructor arguments.
REFINER_META_KEYS = ("name", "condition")


def refiner_from_cfg(rcfg: dict[str, Any]) -> torch.nn.Module | None:
    """Build the refiner named in a ``refiner`` config group (None for ``refiner=none``)."""
    if rcfg["name"] == NO_REFINER:
        return None
    return build_refiner(rcfg["name"], **{k: v for k, v in rcfg.items() if k not in REFINER_META_KEYS})


def sampler_kwargs(scfg: dict[str, Any]) -> dict[str, Any]:
    """Keyword arguments of :func:`drpose.diffusion.refine.refine` from a ``sampler`` config."""
    keys = ("method", "H", "K", "eta", "flip", "seed", "chunk_rows", "precision")
    return {k: scfg[k] for k in keys if k in scfg}


def root_relative(poses: torch.Tensor) -> torch.Tensor:
    """The one root convention of refined poses (..., 17, 3): joint 0 set to exactly zero, every other
    joint as the refiner gave it (as the predictors and the public code; the ground truth is root-relative)."""
    lead = poses.shape[:-2]
    return zero_root(poses.reshape(-1, *poses.shape[-2:])).view(*lead, *poses.shape[-2:])


class DRPoseModule(L.LightningModule):
    """Frozen predictor (always eval mode, no gradients, outputs cached per split) + refiner.

    ``refiner.condition`` (stored in the checkpoint's config, so evaluation uses what was trained) picks the
    conditioning pose y_bar: see :data:`drpose.lit.common.CONDITIONS`.
    """

    def __init__(self, cfg: dict[str, Any]) -> None:
        super().__init__()
        self.save_hyperparameters({"cfg": cfg, "kind": "drpose"})
        self.cfg = cfg
        self.predictor = predictor_from_cfg(cfg["predictor"])
        self.predictor.requires_grad_(False)
        self.refiner = refiner_from_cfg(cfg["refiner"])
        self.condition = check_condition(cfg["refiner"].get("condition", CONDITION_OF_OLD_CHECKPOINTS))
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
        return self.conditioning(x)[0]

    def conditioning(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """(initial pose with flip TTA, y_bar of the normal pass, y_bar of the mirrored pass), (B, 17, 3) each."""
        with torch.no_grad():
            plain, mirrored = predictor_passes(self.predictor, x)
        return (flip_mean(plain, mirrored), *conditioning(plain, mirrored, self.condition))

    def hypotheses(self, batch: dict[str, torch.Tensor], y_bar: torch.Tensor,
                   y_bar_flipped: torch.Tensor | None = None, **kw: Any):
        """H refined hypotheses (B, H, 17, 3), root by :func:`root_relative` (and every step if asked).

        ``y_bar``/``y_bar_flipped``: the conditioning of the normal/mirrored pass (:meth:`conditioning`);
        ``y_bar_flipped`` may be left out only with ``refiner.condition=flip_mean`` (it is flip(y_bar)).
        """
        if y_bar_flipped is None and self.condition != "flip_mean":
            raise ValueError(f"hypotheses: refiner.condition={self.condition} needs y_bar_flipped = f(flip x) "
                             "(use DRPoseModule.conditioning(x))")
        scfg = {**self.test_sampler, **kw}
        return_steps = scfg.pop("return_steps", False)
        out = refine(
            self.refiner, batch["pose_2d"], y_bar, self.diffusion, sample_ids=batch["index"],
            return_steps=return_steps, y_bar_flipped=y_bar_flipped, **sampler_kwargs(scfg),
        )
        hyps, steps = out if return_steps else (out, None)
        return root_relative(hyps), None if steps is None else root_relative(steps)

    # ---- stage 2 training -------------------------------------------------------------------------
    def on_fit_start(self) -> None:
        """Cache the frozen predictor's outputs once per split (it is deterministic in eval mode)."""
        dm = self.trainer.datamodule
        for split in [s for s in ("train", "val") if dm.has_split(s)]:
            cache_predictions(self.predictor, dm.dataset(split), self.condition)

    def training_step(self, batch: dict[str, torch.Tensor], batch_idx: int) -> torch.Tensor:
        y0, y_bar, x = batch["pose_3d"], batch["y_bar"], batch["pose_2d"]  # x0 target: ground truth, metres
        t = self.diffusion.sample_timesteps(len(y0), device=y0.device)  # (B,) per-sample timesteps
        y_t = self.diffusion.q_sample(y0, t, torch.randn_like(y0))  # forward process
        y0_hat = self.refiner(y_t, y_bar, x, t)  # x0-prediction
        loss = self.loss_fn(y0_hat, y0)  # weighted MPJPE on y0_hat only
        self.log("train/loss", loss, prog_bar=True, on_step=True, on_epoch=True, batch_size=len(y0))
        return loss

    def validation_step(self, batch: dict[str, torch.Tensor], batch_idx: int) -> None:
        st = self.cfg["stages"]["refiner"]
        hyps, _ = self.hypotheses(batch, batch["y_bar"], batch["y_bar_flipped"], H=st["val_H"], K=st["val_K"])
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
        plain = self.trainer.datamodule.plain_average
        self.evaluator = PoseEvaluator(arrays.action_names, arrays.scene_names, num_steps=k, plain_average=plain,
                                       **kw).to(self.device)
        n_fig = int(self.cfg.get("eval", {}).get("figures", 0))
        if n_fig > 0:
            self.figure_rows = set(torch.linspace(0, ds.n - 1, n_fig).round().long().tolist())
        self.figure_samples = []

    def predict_batch(self, batch: dict[str, torch.Tensor]):
        """(initial (B, 17, 3), hypotheses (B, H, 17, 3) or None, steps (B, K, H, 17, 3) or None) of a test batch."""
        initial, y_bar, y_bar_flipped = self.conditioning(batch["pose_2d"])
        if self.refiner is None:
            return initial, None, None
        return (initial, *self.hypotheses(batch, y_bar, y_bar_flipped, return_steps=self.per_step))

    def test_step(self, batch: dict[str, torch.Tensor], batch_idx: int) -> None:
        initial, hyps, steps = self.predict_batch(batch)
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


def cache_predictions(predictor: torch.nn.Module, ds, condition: str) -> None:
    """Per-row caches of a split: ``initial`` (flip TTA), ``y_bar`` and ``y_bar_flipped`` (the conditioning
    of the normal and mirrored pass). Rows N..2N-1 of a flip-augmented split show flip(x), so their f(x)
    is the f(flip x) of row i and the other way round."""
    n = ds.n
    plain, mirrored = predict_dataset(predictor, ds.tensors["pose_2d"][:n])  # (N, 17, 3) each
    if len(ds) == 2 * n:  # rows N..2N-1 are the mirrored copies
        plain, mirrored = torch.cat([plain, mirrored]), torch.cat([mirrored, plain])
    y_bar, y_bar_flipped = conditioning(plain, mirrored, condition)
    ds.set_cache("initial", flip_mean(plain, mirrored))
    ds.set_cache("y_bar", y_bar)
    ds.set_cache("y_bar_flipped", y_bar_flipped)
