"""The two graphs of an exported sampler: the predictor with flip TTA, and one DDIM step of the refiner.

Both are plain ``nn.Module`` wrappers around a loaded :class:`~drpose.lit.drpose_module.DRPoseModule`, written
so that ``torch.onnx.export`` sees the same operations as eager ``refine`` (docs/method.md#ddim-sampling): the step clamps the
state, runs the plain and the mirrored pass in one refiner call with the conditioning shared by the H
hypotheses of a sample, averages the un-mirrored passes, clamps y0_hat and applies the DDIM update
(Song et al. 2021, eq. 12) with host-computed coefficients given as an input.
"""

from __future__ import annotations

import warnings
from pathlib import Path

import torch
from torch import Tensor, nn

from drpose.geometry.skeleton import NUM_JOINTS, flip_pose

# Order of the DDIM step's ``coef`` input (float32): see drpose.diffusion.samplers.DDIMStep.
COEF_NAMES = ("sqrt_ab", "sqrt_one_minus_ab", "sqrt_ab_next", "c", "sigma", "clamp")
STEP_INPUTS = ("y", "y_bar", "x", "t", "coef", "z")
STEP_OUTPUTS = ("y_next", "y0_hat")
PREDICTOR_INPUTS, PREDICTOR_OUTPUTS = ("x",), ("initial",)


class PredictorGraph(nn.Module):
    """x (B, 17, 2) -> the predictor's pose with flip TTA (B, 17, 3), as ``DRPoseModule.initial``."""

    def __init__(self, predictor: nn.Module) -> None:
        super().__init__()
        self.predictor = predictor

    def forward(self, x: Tensor) -> Tensor:
        b = x.shape[0]
        both = self.predictor(torch.cat([x, flip_pose(x)]))  # (2B, 17, 3)
        return 0.5 * (both[:b] + flip_pose(both[b:]))  # slices, not chunk(2): no guard on B


class DDIMStepGraph(nn.Module):
    """One DDIM step with flip TTA for U samples x G hypotheses (refiners with grouped conditioning).

    y (U, G, 17, 3) state; y_bar (2, U, 17, 3) initial pose [plain; mirrored]; x (2, U, 17, 2) 2D pose
    [plain; mirrored]; t () int64 timestep; coef (6,) float32 in :data:`COEF_NAMES` order; z (U, G, 17, 3)
    fresh noise. Returns y_next and y0_hat, (U, G, 17, 3) each.
    """

    def __init__(self, refiner: nn.Module) -> None:
        super().__init__()
        if not getattr(refiner, "accepts_group", False) or not hasattr(refiner, "_refine"):
            raise ValueError(f"export: the refiner {type(refiner).__name__} has no grouped conditioning "
                             "(accepts_group and _refine, as SGCTRefiner); only such refiners can be exported")
        self.refiner = refiner

    def forward(self, y: Tensor, y_bar: Tensor, x: Tensor, t: Tensor, coef: Tensor, z: Tensor) -> tuple[Tensor, Tensor]:
        u, g = y.shape[0], y.shape[1]
        n = u * g
        clamp = coef[5]
        state = y.reshape(n, NUM_JOINTS, 3)
        y_in = torch.clamp(state, -clamp, clamp)
        rows = torch.cat([y_in, flip_pose(y_in)])  # (2n, 17, 3) [plain; mirrored], sample-major
        y_bar_rows = y_bar.unsqueeze(2).expand(2, u, g, NUM_JOINTS, 3).reshape(2 * n, NUM_JOINTS, 3)
        out = self.refiner._refine(rows, y_bar_rows, x.reshape(2 * u, NUM_JOINTS, 2), t.expand(2 * u))
        y0_hat = torch.clamp(0.5 * (out[:n] + flip_pose(out[n:])), -clamp, clamp)  # (n, 17, 3)
        eps_hat = (state - coef[0] * y0_hat) / coef[1]
        y_next = coef[2] * y0_hat + coef[3] * eps_hat + coef[4] * z.reshape(n, NUM_JOINTS, 3)
        return y_next.reshape(u, g, NUM_JOINTS, 3), y0_hat.reshape(u, g, NUM_JOINTS, 3)


def example_inputs(u: int = 3, g: int = 4) -> tuple[tuple[Tensor, ...], tuple[Tensor, ...]]:
    """Tracing inputs of (predictor, step); the values only need to be in range."""
    gen = torch.Generator().manual_seed(0)
    rnd = lambda *shape: 0.3 * torch.randn(*shape, generator=gen)  # noqa: E731
    coef = torch.tensor([0.5, 0.8, 0.6, 0.7, 0.1, 1.1])
    step = (rnd(u, g, NUM_JOINTS, 3), rnd(2, u, NUM_JOINTS, 3), rnd(2, u, NUM_JOINTS, 2), torch.tensor(500), coef,
            rnd(u, g, NUM_JOINTS, 3))
    return (rnd(u, NUM_JOINTS, 2),), step


def export_onnx(predictor: nn.Module, refiner: nn.Module, folder: str | Path, opset: int = 18) -> dict[str, str]:
    """Write ``predictor.onnx`` and ``ddim_step.onnx`` into ``folder`` (dynamic batch, samples and
    hypotheses axes); returns their paths. The modules must be in eval mode."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    pred_args, step_args = example_inputs()
    batch, samples, hyps = torch.export.Dim("B"), torch.export.Dim("U"), torch.export.Dim("G")
    jobs = {
        "predictor": (PredictorGraph(predictor), pred_args, PREDICTOR_INPUTS, PREDICTOR_OUTPUTS, {"x": {0: batch}}),
        "ddim_step": (DDIMStepGraph(refiner), step_args, STEP_INPUTS, STEP_OUTPUTS,
                      {"y": {0: samples, 1: hyps}, "y_bar": {1: samples}, "x": {1: samples}, "t": None, "coef": None,
                       "z": {0: samples, 1: hyps}}),
    }
    paths = {}
    for name, (graph, args, inputs, outputs, dynamic) in jobs.items():
        path = folder / f"{name}.onnx"
        # Gradients on: the models' eval-time row slicing (run_in_chunks) stays out of the traced graph.
        with torch.enable_grad(), warnings.catch_warnings():
            warnings.filterwarnings("ignore", message=".*axis name.*", category=UserWarning)  # U, G named once
            torch.onnx.export(graph.eval(), args, str(path), dynamo=True, opset_version=opset, input_names=list(inputs),
                              output_names=list(outputs), dynamic_shapes=dynamic, optimize=True, verbose=False)
        paths[name] = str(path)
    return paths
