"""What predict.py's predictor and refiner read of each frame: the frame itself, or for a temporal predictor
or a window refiner its window; and the ``causal`` option checked against the checkpoint.

A temporal predictor (``predictor=tcn``) gets, for every frame, the receptive field's frames of the followed
person's normalised 2D around it (its centre) or, causal, ending at it, built by :mod:`drpose.data.windows`
as training builds them: the frames of one run, the run's edge frame repeated where a window runs past its
ends. A frame without the person ends a run (restart): no window reaches across a gap of absent frames, and
each gap is a run of its own over the absent frames' filled keypoints (flagged ``valid=False``); causal, so
are the first frames where a joint has not been seen yet. A window refiner (``refiner.window`` T) gets the
T frames' windows built the same way. The windows of a causal checkpoint hold the frame and earlier frames
only (docs/keypoints.md, "Temporal checkpoints").
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch
from torch import nn

from drpose.data.windows import WindowView, run_windows
from drpose.errors import UserError
from drpose.lit.common import window_of


def causal_mode(option: bool | None, predictor: nn.Module, path: Path, refiner: nn.Module | None = None) -> bool:
    """predict.py's ``causal``: null follows the checkpoint (causal when its temporal predictor or window
    refiner is, else false); true or false must agree with a model that reads windows (single-frame models
    take either)."""
    if option is not None and not isinstance(option, bool):
        raise UserError(f"causal={option!r}: expected true, false or null (null: as the checkpoint)")
    windowed = [(name, m) for name, m in (("temporal predictor", predictor), ("window refiner", refiner))
                if window_of(m) > 1]
    if not windowed:
        return bool(option)
    name, model = windowed[0]
    own, field = bool(model.causal), window_of(model)
    if option is not None and option != own:
        sees = "only the frame and earlier ones" if own else f"{field // 2} later frames for each frame"
        raise UserError(f"causal={str(option).lower()}: ckpt_path={path} has a {'causal' if own else 'centred'} "
                        f"{name} (windows of {field} frames, it sees {sees}): "
                        + ("leave causal unset or set causal=true" if own else
                           "use a causal checkpoint (trained with data.causal=true) or a single-frame one"))
    return own


def model_frames(model: nn.Module | None, x: torch.Tensor, gaps: np.ndarray, causal: bool) -> torch.Tensor | WindowView:
    """What ``model`` (the predictor or the refiner) reads of frames ``x`` (N, 17, 2): ``x`` itself, or for a
    model that reads T-frame windows (:func:`window_of`) a :class:`WindowView` whose slice ``[a:b]`` is
    (b - a, T, 17, 2), runs broken where ``gaps`` (N,) (frames without the person) changes."""
    size = window_of(model)
    if size == 1:
        return x
    rows = run_windows(np.asarray(gaps, dtype=bool), size, causal)  # (N, T)
    return WindowView(x, torch.as_tensor(rows, device=x.device))


def describe(model: nn.Module | None, causal: bool) -> str:
    """The log's name of a model's input: single frames, or windows of T frames (centred or causal)."""
    size = window_of(model)
    if size == 1:
        return "single frames" + (", causal" if causal else "")
    return f"windows of {size} frames, {'causal' if causal else 'centred'}"
