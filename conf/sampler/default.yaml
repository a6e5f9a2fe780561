# Multi-hypothesis DDIM refinement (docs/method.md#diffusion). Every key but `stop` and `noise` is a keyword argument
# of drpose.diffusion.refine; DRPoseModule.hypotheses turns `noise` into the rows' noise ids (sample_ids).
method: ddim        # the sampling algorithm: a name in drpose.diffusion.SAMPLERS
H: 10               # hypotheses per sample (independent noises sharing x and y_bar)
K: 1                # DDIM steps (grid reversed(linspace(-1, T-1, K+1).int()))
eta: 1.0            # DDIM stochasticity; 1 as in the paper
flip: true          # flip test-time augmentation inside every step (2 refiner passes per step)
seed: 0             # key of the counter-based noise (with the sample index, hypothesis and step)
chunk_rows: 65536   # most rows per refiner call (both flip passes counted); bounds memory
precision: fp32     # fp32 | bf16 (a bf16 copy of the refiner, sampler state in fp32)
compile: false      # torch.compile the refiner's row slice (drpose.diffusion.prepared; pays off on long evals)
noise: frame        # frame: each frame its own noise (the paper) | sequence: the frames of a (clip, camera) share it (docs/temporal.md)
# Which DDIM step is reported (drpose.evaluation.stopping_step): last | fit (eval.split=val: choose, per reduction, the step
# with the lowest validation MPJPE, stored in <ckpt>.stop.json) | val (test: add val_stop/* at that step).
stop: last
