"""One test run: the test pass scored by every metric (:mod:`~drpose.evaluation.evaluator`, through the
Lightning callback :mod:`~drpose.evaluation.callback`), the uncertainty and its calibration, the DDIM stopping
step, provenance, and the files it writes (:func:`drpose.evaluation.test_run.run_test`)."""
