"""Figures (drawing only, on matplotlib's Agg canvas): poses in the style of the paper's Figure 5 and H/K
sweep plots (:mod:`~drpose.vis.poses`), the prediction overlay (:mod:`~drpose.vis.overlay`) and the
uncertainty figures (:mod:`~drpose.vis.uncertainty`). Reading and writing videos stays in inference/."""
