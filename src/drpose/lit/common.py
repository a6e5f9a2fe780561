"""Pieces both training stages share: the published LR schedule, losses, the frozen predictor."""

from __future__ import annotations

from collections.abc import Callable

import torch
from torch import nn

from drpose.errors import UserError
from drpose.geometry.skeleton import NUM_JOINTS, flip_pose
from drpose.metrics.losses import mpjpe_loss, weighted_mpjpe

LOSSES: dict[str, Callable[[torch.Tensor, torch.Tensor], torch.Tensor]] = {
    "weighted_mpjpe": weighted_mpjpe,
    "mpjpe": mpjpe_loss,
}


def lr_factor(epoch: int, decay: float, decay_every_5: float) -> float:
    """LR multiplier at the start of 0-based ``epoch``: after each finished epoch e (1-based),
    lr *= decay_every_5 if e % 5 == 0 else decay (docs/method.md#training)."""
    factor = 1.0
    for e in range(1, epoch + 1):
        factor *= decay_every_5 if e % 5 == 0 else decay
    return factor


class PublishedAdam(torch.optim.Adam):
    """Both stages' optimiser: Adam (amsgrad) whose :meth:`schedule` is the published per-epoch LR decay.

    The ``optim`` config names it with ``_partial_: true`` (``hydra.utils.instantiate`` gives the factory
    ``params -> optimiser`` the LightningModules take): a checkpoint's stored config may only name drpose
    classes (:mod:`drpose.checkpoints.trust`), so the class lives here rather than as ``torch.optim.Adam``.
    """

    def __init__(self, params, lr: float, amsgrad: bool = True, decay: float = 0.95, decay_every_5: float = 0.5) -> None:
        super().__init__(params, lr=lr, amsgrad=amsgrad)
        self.decay, self.decay_every_5 = decay, decay_every_5

    def schedule(self) -> torch.optim.lr_scheduler.LambdaLR:
        """The per-epoch schedule of :func:`lr_factor` on this optimiser (stepped once per epoch)."""
        decay, every5 = self.decay, self.decay_every_5
        return torch.optim.lr_scheduler.LambdaLR(self, lambda e: lr_factor(e, decay, every5))


def lightning_optimizers(optimizer: Callable[..., PublishedAdam], params) -> dict:
    """``configure_optimizers``' answer for an optimiser factory: the optimiser and its per-epoch schedule."""
    opt = optimizer(params)
    return {"optimizer": opt, "lr_scheduler": {"scheduler": opt.schedule(), "interval": "epoch"}}


# The refiner's conditioning pose y_bar (``refiner.condition``) for the normal and the mirrored flip pass:
# flip_mean: both passes get the flip-averaged predictor output m = 1/2 (f(x) + flip f(flip x)), the
#            mirrored pass flip(m) (and training conditions on m);
# paper:     the normal pass gets f(x), the mirrored pass f(flip x), training f(x) (the public code).
CONDITIONS = ("flip_mean", "paper")


def check_condition(condition: str) -> str:
    if condition not in CONDITIONS:
        raise ValueError(f"refiner.condition={condition!r}: expected one of {list(CONDITIONS)}")
    return condition


# The batch key a predictor reads: a window of frames (B, T, 17, 2) for a temporal one (``temporal = True``,
# e.g. predictor=tcn), the sample's own frame (B, 17, 2) otherwise.
WINDOW_KEY = "pose_2d_window"


def predictor_input_key(predictor: nn.Module) -> str:
    """``pose_2d_window`` for a temporal predictor, else ``pose_2d``."""
    return WINDOW_KEY if getattr(predictor, "temporal", False) else "pose_2d"


def predictor_input(predictor: nn.Module, batch: dict[str, torch.Tensor]) -> torch.Tensor:
    """What ``predictor`` reads of a batch: (B, T, 17, 2) for a temporal predictor, else (B, 17, 2)."""
    key = predictor_input_key(predictor)
    if key not in batch:
        field = getattr(predictor, "receptive_field", "?")
        raise UserError(f"the predictor {type(predictor).__name__} reads windows of frames, but the batches have "
                        f"none: set data.window (odd, >= its receptive field {field})")
    return batch[key]


def check_windows(predictor: nn.Module, window: int, causal: bool) -> None:
    """A temporal predictor needs the DataModule's windows to hold its receptive field, causal as it is."""
    if not getattr(predictor, "temporal", False):
        return
    rf, own_causal = int(predictor.receptive_field), bool(predictor.causal)
    if window < rf or own_causal != bool(causal):
        raise UserError(f"predictor {type(predictor).__name__} (receptive field {rf}, causal={own_causal}) needs "
                        f"data.window >= {rf} and data.causal={str(own_causal).lower()}; the data has "
                        f"data.window={window}, data.causal={str(bool(causal)).lower()}")


def window_of(model: nn.Module | None) -> int:
    """The frames a model reads per output frame: a temporal predictor's receptive field, a window refiner's
    window (``refiner.window``, docs/temporal.md), else 1."""
    if getattr(model, "temporal", False):
        return int(model.receptive_field)
    if getattr(model, "reads_window", False):
        return int(model.window)
    return 1


def refiner_input(refiner: nn.Module, batch: dict[str, torch.Tensor]) -> torch.Tensor:
    """The refiner's 2D condition of a batch: the window (B, T, 17, 2) for one that reads a window, else (B, 17, 2)."""
    if window_of(refiner) == 1:
        return batch["pose_2d"]
    if WINDOW_KEY not in batch:
        raise UserError(f"the refiner is conditioned on windows of {refiner.window} frames, but the batches have "
                        f"none: set data.window={refiner.window}")
    return batch[WINDOW_KEY]


def check_refiner_windows(refiner: nn.Module | None, window: int, causal: bool) -> None:
    """A refiner conditioned on T frames needs the DataModule's windows to be exactly T frames, causal as it is."""
    if window_of(refiner) == 1:
        return
    own, own_causal = int(refiner.window), bool(refiner.causal)
    if window != own or own_causal != bool(causal):
        raise UserError(f"the refiner is conditioned on windows of {own} frames (causal={str(own_causal).lower()}): "
                        f"it needs data.window={own} and data.causal={str(own_causal).lower()}; the data has "
                        f"data.window={window}, data.causal={str(bool(causal)).lower()}")


def predictor_passes(predictor: nn.Module, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """f(x) and f(flip x), both (B, 17, 3), from one predictor call on (2B, 17, 2) (or windows (2B, T, 17, 2))."""
    plain, mirrored = predictor(torch.cat([x, flip_pose(x)])).chunk(2)
    return plain, mirrored


def flip_mean(plain: torch.Tensor, mirrored: torch.Tensor) -> torch.Tensor:
    """Flip test-time augmentation of the predictor: 1/2 (f(x) + flip f(flip x)) (docs/method.md#training)."""
    return 0.5 * (plain + flip_pose(mirrored))


def conditioning(plain: torch.Tensor, mirrored: torch.Tensor, condition: str) -> tuple[torch.Tensor, torch.Tensor]:
    """(y_bar of the normal pass, y_bar of the mirrored pass) from f(x) and f(flip x) (see CONDITIONS)."""
    if check_condition(condition) == "paper":
        return plain, mirrored
    m = flip_mean(plain, mirrored)
    return m, flip_pose(m)


def predict_with_flip(predictor: nn.Module, x: torch.Tensor, flip: bool = True) -> torch.Tensor:
    """Predictor output with test-time flip: mean of f(x) and flip(f(flip(x))) (docs/method.md#training)."""
    if not flip:
        return predictor(x)
    return flip_mean(*predictor_passes(predictor, x))


@torch.inference_mode()
def predict_dataset(predictor: nn.Module, pose_2d: torch.Tensor, chunk: int = 8192) -> tuple[torch.Tensor, torch.Tensor]:
    """Frozen predictor over a whole split (chunked): f(x) and f(flip x), (N, 17, 3) each, for the
    per-dataset caches of the initial and the conditioning poses. ``pose_2d``: (N, 17, 2), or anything that
    gives the windows (b, T, 17, 2) of a slice of rows (:class:`drpose.data.windows.WindowView`)."""
    was_training = predictor.training
    predictor.eval()
    device = next(predictor.parameters()).device
    plain, mirrored = [], []
    for i in range(0, len(pose_2d), chunk):
        a, b = predictor_passes(predictor, pose_2d[i : i + chunk].to(device))
        plain.append(a.cpu())
        mirrored.append(b.cpu())
    predictor.train(was_training)
    if not plain:
        empty = torch.zeros((0, NUM_JOINTS, 3))
        return empty, empty.clone()
    return torch.cat(plain), torch.cat(mirrored)
