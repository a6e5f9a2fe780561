"""The one vocabulary of the reductions (drpose.reduction_names) covers exactly what the evaluator computes and
is what the Table 5 writer prints."""

from __future__ import annotations

from drpose.evaluation.evaluator import REDUCERS
from drpose.reduction_names import REDUCTION_NAMES
from drpose.reporting.sweep_tables import table5


def test_names_cover_exactly_the_evaluated_reductions() -> None:
    assert list(REDUCTION_NAMES) == ["p_agg", "j_agg", "oracle_p_best", "oracle_j_best"]
    assert set(REDUCTION_NAMES) == set(REDUCERS)
    # The oracle reductions are exactly those whose results.json key says so.
    assert {k for k, r in REDUCTION_NAMES.items() if r.oracle} == {k for k in REDUCERS if k.startswith("oracle_")}
    assert all("oracle" in r.table_label for r in REDUCTION_NAMES.values() if r.oracle)


def test_table5_rows_carry_the_labels_and_the_numbers_of_their_keys() -> None:
    rows = [{"sampler.H": "1", "sampler.K": "1", **{f"{k}/mpjpe": str(10.0 + i) for i, k in enumerate(REDUCTION_NAMES)}}]
    text = table5(rows)
    for i, r in enumerate(REDUCTION_NAMES.values()):
        line = next(row for row in text.splitlines() if row.startswith(f"| {r.table_label} |"))
        assert f"{10.0 + i:.1f}" in line
