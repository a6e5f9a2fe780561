"""Exported samplers: the predictor and one DDIM step of the refiner as ONNX graphs, and their runner."""
