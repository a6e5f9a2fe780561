"""Networks: initial predictors (``dcgct``, ``htnet``, ``mlp``, ``tcn``) and refiners (``sgct_prm``, ``sgct``).

Importing this package registers every model with :mod:`drpose.models.registry`.
"""

from drpose.models import dcgct, htnet, mlp, sgct, tcn  # noqa: F401  (registration side effects)
from drpose.models.registry import build_predictor, build_refiner

__all__ = ["build_predictor", "build_refiner"]
