# Cosine schedule (docs/method.md#diffusion): T steps, offset s, clamp of y_t and y0_hat in metres.
T: 1000
s: 0.008
clamp: 1.1
