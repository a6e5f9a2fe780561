"""Tables and summaries built from result files (``summary.csv`` of a sweep, the ``results.json`` files of a
benchmark run): ``python -m drpose.reporting.sweep_tables``, ``python -m drpose.reporting.cmu_tables`` and the
sweep-summary Hydra callback. Reads files, never runs a model."""
