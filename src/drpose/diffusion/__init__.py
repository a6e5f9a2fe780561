"""The diffusion process: schedule, counter-based noise, samplers, multi-hypothesis refinement, reduction."""

from drpose.diffusion.noise import row_noise, splitmix64
from drpose.diffusion.reduction import aggregate_jpma, average, oracle_best_joint, oracle_best_pose
from drpose.diffusion.refine import refine, refine_naive
from drpose.diffusion.samplers import SAMPLERS, DDIMStep, ddim_steps, sample_ddim
from drpose.diffusion.schedule import GaussianDiffusion, cosine_alpha_bar, create_diffusion

__all__ = [
    "DDIMStep", "GaussianDiffusion", "SAMPLERS", "aggregate_jpma", "average",
    "cosine_alpha_bar", "create_diffusion", "ddim_steps", "oracle_best_joint",
    "oracle_best_pose", "refine", "refine_naive", "row_noise", "sample_ddim", "splitmix64",
]
