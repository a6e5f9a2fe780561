"""drpose: diffusion-based refinement and multi-hypothesis 3D human pose estimation."""

__version__ = "0.1.0"
