# No refiner: the initial predictor alone (handled by the training code; not in the registry).
name: none
