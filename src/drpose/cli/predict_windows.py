"""What predict.py's predictor reads of each frame: the frame itself, or for a temporal checkpoint its window;
and the ``causal`` option checked against the checkpoint.

A temporal predictor (``predictor=tcn``) gets, for every frame, the receptive field's frames of the followed
person's normalised 2D around it (its centre) or, causal, ending at it, built by :mod:`drpose.data.windows`
as training builds them: the frames of one run, the run's edge frame repeated where a window runs past its
ends. A frame without the person ends a run (restart): no window reaches across a gap of absent frames, and
each gap is a run of its own over the absent frames' filled keypoints (flagged ``valid=False``); causal, so
are the first frames where a joint has not been seen yet. The windows of a causal checkpoint hold the frame
and earlier frames only (docs/keypoints.md, "Temporal checkpoints").
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch
from torch import nn

from drpose.data.windows import WindowView, run_windows
from drpose.errors import UserError


def causal_mode(option: bool | None, predictor: nn.Module, path: Path) -> bool:
    """predict.py's ``causal``: null follows the checkpoint (a causal temporal predictor: true, else false);
    true or false must agree with a temporal predictor (a single-frame one takes either)."""
    if option is not None and not isinstance(option, bool):
        raise UserError(f"causal={option!r}: expected true, false or null (null: as the checkpoint)")
    if not getattr(predictor, "temporal", False):
        return bool(option)
    own, field = bool(predictor.causal), int(predictor.receptive_field)
    if option is not None and option != own:
        sees = "only the frame and earlier ones" if own else f"{field // 2} later frames for each frame"
        raise UserError(f"causal={str(option).lower()}: ckpt_path={path} is a {'causal' if own else 'centred'} "
                        f"temporal predictor (receptive field {field}, it sees {sees}): "
                        + ("leave causal unset or set causal=true" if own else
                           "use a causal checkpoint (trained with data.causal=true) or a single-frame one"))
    return own


def predictor_frames(predictor: nn.Module, x: torch.Tensor, gaps: np.ndarray,
                     causal: bool) -> torch.Tensor | WindowView:
    """What the predictor reads of frames ``x`` (N, 17, 2): ``x`` itself, or for a temporal predictor a
    :class:`WindowView` whose slice ``[a:b]`` is (b - a, RF, 17, 2), runs broken where ``gaps`` (N,) (frames
    without the person) changes."""
    if not getattr(predictor, "temporal", False):
        return x
    rows = run_windows(np.asarray(gaps, dtype=bool), int(predictor.receptive_field), causal)  # (N, RF)
    return WindowView(x, torch.as_tensor(rows, device=x.device))


def describe(predictor: nn.Module, causal: bool) -> str:
    """The log's name of the predictor's input: single frames, or windows of RF frames (centred or causal)."""
    if not getattr(predictor, "temporal", False):
        return "single frames" + (", causal" if causal else "")
    return f"windows of {predictor.receptive_field} frames, {'causal' if causal else 'centred'}"
