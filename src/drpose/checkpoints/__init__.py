"""Every rule about checkpoint files: found from what the user typed, written atomically, read safely
(``weights_only=True``, only drpose classes in the stored config), upgraded from old formats in one place
(:mod:`~drpose.checkpoints.stored`), and what is stored beside the weights: the kept epochs
(:mod:`~drpose.checkpoints.selection`), the uncertainty calibration (:mod:`~drpose.checkpoints.calibration`)
and the stopping-step sidecar (:mod:`~drpose.checkpoints.stop_sidecar`). Knows no LightningModule and no
test run."""
