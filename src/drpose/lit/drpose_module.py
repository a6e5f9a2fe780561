"""Stage 2 and the test-time predictions: a frozen initial predictor and the trainable diffusion refiner
(docs/method.md#training, docs/method.md#diffusion). The test pass is scored by
:class:`drpose.evaluation.callback.PoseEvaluation`."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, NamedTuple

import lightning as L
import torch
from torch import nn
from torchmetrics import MeanMetric

from drpose.diffusion.reduction import average
from drpose.diffusion.refine import refine
from drpose.diffusion.schedule import GaussianDiffusion
from drpose.geometry.skeleton import flip_pose
from drpose.lit.common import (
    CONDITIONS,
    check_condition,
    check_refiner_windows,
    check_windows,
    conditioning,
    flip_mean,
    lightning_optimizers,
    predict_dataset,
    predictor_input,
    predictor_input_key,
    predictor_passes,
    refiner_input,
)
from drpose.metrics.functional import mpjpe
from drpose.models.layers import zero_root

# Validation of stage 2 (model selection): one hypothesis, one step, as the paper's tables.
VAL_SAMPLER = {"H": 1, "K": 1}
# The keys of a sampler setting that are keyword arguments of refine (``stop`` is drpose.evaluation.stopping_step's).
SAMPLER_KEYS = ("method", "H", "K", "eta", "flip", "seed", "chunk_rows", "precision", "compile")


class PredictorOutputs(NamedTuple):
    """What the frozen predictor gives a batch of 2D poses, each (B, 17, 3) in metres."""

    initial: torch.Tensor  # the initial pose, flip TTA: 1/2 (f(x) + flip f(flip x))
    y_bar: torch.Tensor  # the conditioning of the normal pass (refiner.condition)
    y_bar_flipped: torch.Tensor  # the conditioning of the mirrored pass
    flip_gap: torch.Tensor  # f(x) - flip f(flip x): the passes' disagreement (the uncertainty's flip term)


def sampler_kwargs(scfg: dict[str, Any]) -> dict[str, Any]:
    """Keyword arguments of :func:`drpose.diffusion.refine.refine` from a ``sampler`` config."""
    return {k: scfg[k] for k in SAMPLER_KEYS if k in scfg}


def noise_ids(batch: dict[str, torch.Tensor], noise: str) -> torch.Tensor:
    """The (B,) int64 ids that key each row's sampler noise (:func:`drpose.diffusion.noise.row_noise`).

    ``frame`` (the paper): the row's own index, so every frame draws its hypotheses' noise alone and the
    refined poses of a video jitter by the noise's differences. ``sequence``: one id per (clip, camera), so
    every frame of a sequence starts hypothesis h from the same noise and the refined poses follow their
    inputs smoothly; each frame's noise is still a standard normal draw (the same law as ``frame``)."""
    if noise == "frame":
        return batch["index"]
    missing = [k for k in ("clip", "view") if k not in batch]
    if noise != "sequence" or missing:
        raise ValueError(f"noise_ids: noise={noise!r} with batch keys {sorted(batch)}; expected 'frame', or "
                         "'sequence' with the batch's clip and view")
    return batch["clip"].long() * (1 << 16) + batch["view"].long()  # (B,) cameras < 65,536 per clip


def root_relative(poses: torch.Tensor) -> torch.Tensor:
    """The one root convention of refined poses (..., 17, 3): joint 0 set to exactly zero, every other
    joint as the refiner gave it (as the predictors and the public code; the ground truth is root-relative)."""
    lead = poses.shape[:-2]
    return zero_root(poses.reshape(-1, *poses.shape[-2:])).view(*lead, *poses.shape[-2:])


class DRPoseModule(L.LightningModule):
    """Frozen predictor (always eval mode, no gradients, outputs cached per split) + refiner.

    Every part is passed in (:func:`drpose.lit.build.drpose_module` builds them from a resolved config):

    - ``predictor``: the trained initial predictor, ``(B, 17, 2) -> (B, 17, 3)``, frozen here;
    - ``refiner``: the diffusion refiner (None: the predictor alone, ``refiner=none``);
    - ``diffusion``: the noise schedule (:class:`~drpose.diffusion.schedule.GaussianDiffusion`);
    - ``loss``: stage 2's training loss on the x0-prediction, ``(pred, target) -> scalar``;
    - ``optimizer``: a factory ``params -> optimiser`` with a ``schedule()`` (``optim``, ``_partial_: true``);
    - ``sampler``: keyword arguments of :func:`drpose.diffusion.refine.refine` for the test pass (``sampler``
      group; ``return_steps`` adds every step); ``val_sampler`` overrides them in validation (H, K);
    - ``condition``: the conditioning pose y_bar, see :data:`drpose.lit.common.CONDITIONS`;
    - ``calibration``: a checkpoint's per-K scales of the spread (:mod:`drpose.evaluation.uncertainty`), or None;
    - ``config``: the resolved config the parts were built from. It is never read here: it is stored as the
      hyper-parameters, so that every checkpoint describes itself (:func:`drpose.evaluation.test_run.load_drpose`).
    """

    def __init__(
        self,
        predictor: nn.Module,
        refiner: nn.Module | None,
        diffusion: GaussianDiffusion,
        loss: Callable[[torch.Tensor, torch.Tensor], torch.Tensor],
        optimizer: Callable[..., torch.optim.Optimizer] | None,
        sampler: dict[str, Any],
        condition: str = CONDITIONS[0],
        val_sampler: dict[str, Any] | None = None,
        calibration: dict[str, Any] | None = None,
        config: dict[str, Any] | None = None,
    ) -> None:
        super().__init__()
        self.save_hyperparameters({"cfg": config, "kind": "drpose"})
        self.predictor = predictor
        self.predictor.requires_grad_(False)
        self.refiner = refiner
        self.condition = check_condition(condition)
        self.diffusion = diffusion
        self.loss_fn = loss
        self.optimizer = optimizer
        self.sampler = dict(sampler)
        self.val_sampler = dict(VAL_SAMPLER if val_sampler is None else val_sampler)
        self.calibration = calibration
        self.val_mpjpe = MeanMetric()
        self.val_initial = MeanMetric()

    @property
    def cfg(self) -> dict[str, Any] | None:
        """The stored config (read by bench/ and export/ for names and the schedule); never read here."""
        return self.hparams["cfg"]

    def with_sampler(self, sampler: dict[str, Any]) -> "DRPoseModule":
        """A module with other sampler settings that shares this one's networks, schedule and calibration
        (this one is left as it is): what an evaluation at another H, K or seed runs."""
        return DRPoseModule(self.predictor, self.refiner, self.diffusion, self.loss_fn, self.optimizer, sampler,
                            self.condition, self.val_sampler, self.calibration, self.cfg)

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

    def conditioning(self, x: torch.Tensor) -> PredictorOutputs:
        """The frozen predictor's outputs for 2D poses x (B, 17, 2) (a temporal predictor: windows (B, T, 17, 2)),
        each (B, 17, 3) (:class:`PredictorOutputs`)."""
        with torch.no_grad():
            plain, mirrored = predictor_passes(self.predictor, x)
        return PredictorOutputs(flip_mean(plain, mirrored), *conditioning(plain, mirrored, self.condition),
                                plain - flip_pose(mirrored))

    def hypotheses(self, batch: dict[str, torch.Tensor], y_bar: torch.Tensor,
                   y_bar_flipped: torch.Tensor | None = None, **kw: Any):
        """H refined hypotheses (B, H, 17, 3), root by :func:`root_relative` (and every step if asked).

        ``y_bar``/``y_bar_flipped``: the conditioning of the normal/mirrored pass (:meth:`conditioning`);
        ``y_bar_flipped`` may be left out only with ``refiner.condition=flip_mean`` (it is flip(y_bar)).
        ``kw`` overrides the module's sampler settings for this call.
        """
        if y_bar_flipped is None and self.condition != "flip_mean":
            raise ValueError(f"hypotheses: refiner.condition={self.condition} needs y_bar_flipped = f(flip x) "
                             "(use DRPoseModule.conditioning(x))")
        scfg = {**self.sampler, **kw}
        return_steps = scfg.pop("return_steps", False)
        ids = noise_ids(batch, scfg.pop("noise", "frame"))  # (B,) what keys each row's noise
        out = refine(
            self.refiner, refiner_input(self.refiner, batch), y_bar, self.diffusion, sample_ids=ids,
            return_steps=return_steps, y_bar_flipped=y_bar_flipped, **sampler_kwargs(scfg),
        )
        hyps, steps = out if return_steps else (out, None)
        return root_relative(hyps), None if steps is None else root_relative(steps)

    # ---- stage 2 training -------------------------------------------------------------------------
    def cached_poses(self, pose_2d: torch.Tensor) -> dict[str, tuple[torch.Tensor, torch.Tensor]]:
        """What the DataModule caches per row (:meth:`drpose.data.datamodule.PoseDataModule.cache_predictions`):
        for 2D poses x (N, 17, 2) (windows (N, T, 17, 2) for a temporal predictor), each name's value for x and
        for its mirror flip(x): ``initial`` (flip TTA), ``y_bar`` and ``y_bar_flipped`` (the conditioning of
        the normal and the mirrored pass). One predictor
        pass serves both: f(x) and f(flip x) of x are f(flip x') and f(x') of its mirror x' = flip x."""
        plain, mirrored = predict_dataset(self.predictor, pose_2d)  # (N, 17, 3) each
        of_x = (flip_mean(plain, mirrored), *conditioning(plain, mirrored, self.condition))
        of_mirror = (flip_mean(mirrored, plain), *conditioning(mirrored, plain, self.condition))
        return {name: (a, b) for name, a, b in zip(("initial", "y_bar", "y_bar_flipped"), of_x, of_mirror)}

    def on_fit_start(self) -> None:
        """The DataModule caches the frozen predictor's outputs once per split (deterministic in eval mode)."""
        dm = self.trainer.datamodule
        check_windows(self.predictor, getattr(dm, "window", 1), getattr(dm, "causal", False))
        check_refiner_windows(self.refiner, getattr(dm, "window", 1), getattr(dm, "causal", False))
        dm.cache_predictions(self.cached_poses, splits=("train", "val"), inputs=predictor_input_key(self.predictor))

    def on_after_batch_transfer(self, batch: dict[str, torch.Tensor], dataloader_idx: int) -> dict[str, torch.Tensor]:
        """Rows the training augmentation replaced (``augmented``, :mod:`drpose.data.augment_rows`) get the frozen
        predictor's outputs on their new 2D (both flip passes, ``refiner.condition``) in place of the cache's
        (NaN there); before any callback sees the batch."""
        fresh = batch.get("augmented")
        if fresh is None or not bool(fresh.any()):
            return batch
        # Eval mode again: after each validation Lightning restores every submodule's captured mode, which for a
        # module built in train mode puts the predictor back in train mode (BatchNorm statistics would move).
        self.predictor.eval()
        pred = self.conditioning(batch["pose_2d"][fresh])
        for name, value in (("initial", pred.initial), ("y_bar", pred.y_bar), ("y_bar_flipped", pred.y_bar_flipped)):
            if name in batch:
                batch[name][fresh] = value
        return batch

    def training_step(self, batch: dict[str, torch.Tensor], batch_idx: int) -> torch.Tensor:
        y0, y_bar, x = batch["pose_3d"], batch["y_bar"], refiner_input(self.refiner, batch)  # x0 target: metres
        t = self.diffusion.sample_timesteps(len(y0), device=y0.device)  # (B,) per-sample timesteps
        y_t = self.diffusion.q_sample(y0, t, torch.randn_like(y0))  # forward process
        y0_hat = self.refiner(y_t, y_bar, x, t)  # x0-prediction
        loss = self.loss_fn(y0_hat, y0)  # weighted MPJPE on y0_hat only
        self.log("train/loss", loss, prog_bar=True, on_step=True, on_epoch=True, batch_size=len(y0))
        return loss

    def validation_step(self, batch: dict[str, torch.Tensor], batch_idx: int) -> None:
        hyps, _ = self.hypotheses(batch, batch["y_bar"], batch["y_bar_flipped"], **self.val_sampler, return_steps=False)
        self.val_mpjpe.update(mpjpe(average(hyps), batch["pose_3d"]) * 1000.0)
        self.val_initial.update(mpjpe(batch["initial"], batch["pose_3d"]) * 1000.0)

    def on_validation_epoch_end(self) -> None:
        self.log("val/mpjpe", self.val_mpjpe.compute(), prog_bar=True)
        self.log("val/initial_mpjpe", self.val_initial.compute())
        self.val_mpjpe.reset()
        self.val_initial.reset()

    def configure_optimizers(self) -> dict[str, Any]:
        return lightning_optimizers(self.optimizer, self.refiner.parameters())

    # ---- evaluation: the predictions; drpose.evaluation.callback.PoseEvaluation scores them --------
    def predict_batch(self, batch: dict[str, torch.Tensor]):
        """(initial (B, 17, 3), hypotheses (B, H, 17, 3) or None, steps (B, K, H, 17, 3) or None, flip_gap
        (B, 17, 3)) of a test batch, under the module's sampler settings (steps with ``return_steps``)."""
        pred = self.conditioning(predictor_input(self.predictor, batch))  # (B, 17, 3) each
        if self.refiner is None:
            return pred.initial, None, None, pred.flip_gap
        return (pred.initial, *self.hypotheses(batch, pred.y_bar, pred.y_bar_flipped), pred.flip_gap)

    def test_step(self, batch: dict[str, torch.Tensor], batch_idx: int) -> dict[str, torch.Tensor | None]:
        initial, hyps, steps, flip_gap = self.predict_batch(batch)
        return {"initial": initial, "hypotheses": hyps, "steps": steps, "flip_gap": flip_gap}
