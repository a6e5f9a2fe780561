"""The one vocabulary of the reductions of H hypotheses: results.json key -> long name -> the paper's Table 5 label.

The keys are the prefixes of the ``results.json`` metrics (``p_agg/mpjpe``, ...), kept as they are because users'
scripts read them; every table, figure and document names a reduction through this table. Oracle reductions read
the ground truth: upper bounds, never deployable, and labelled so wherever their numbers appear.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class ReductionName:
    """How one reduction is called: its long name, its row label in Table 5, and whether it is an oracle."""

    long_name: str
    table_label: str
    oracle: bool


REDUCTION_NAMES: dict[str, ReductionName] = {
    "p_agg": ReductionName("average of the H hypotheses (pose aggregation)", "Average (P-Agg)", oracle=False),
    "j_agg": ReductionName("joint-wise aggregation by 2D reprojection (JPMA)", "Aggregate (J-Agg, JPMA)",
                           oracle=False),
    "oracle_p_best": ReductionName("best pose of H against the ground truth", "oracle: best pose of H (P-Best)",
                                   oracle=True),
    "oracle_j_best": ReductionName("best joint of H against the ground truth", "oracle: best joint of H (J-Best)",
                                   oracle=True),
}
