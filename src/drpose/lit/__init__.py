"""LightningModules: the predictor stage and the refiner stage (frozen predictor + trainable refiner)."""
