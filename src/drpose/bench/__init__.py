"""``python -m drpose.bench``: sampling, training and predictor throughput, FLOPs, memory and bf16.

Every rate is the median over repeats after a warm-up. The machine's own matrix-multiply rate is measured in
the same process, so each figure is also a fraction of what this hardware does, and the public code's figures
(docs/method.md#the-published-code-as-reference) give ratios. Writes ``bench.json`` (layout in
docs/benchmarks.md) and prints a table. The models are the repository's configs (``conf/predictor``,
``conf/refiner``, ...), composed by Hydra as ``train.py`` composes them, with random weights, or a trained
``--ckpt``; the inputs are the embedded synthetic dataset (``conf/data/synthetic``), or the CMU test poses when
the checkpoint was trained on CMU (``--data``).

Modules: ``cli`` (flags), ``run`` (the sequence of measurements), ``build`` (config, model, data), ``measure``
(sampling, one pass, training, bf16), ``eval_row`` (eval.py's test loop), ``export_row`` (the ONNX sampler),
``contended_row`` (beside a busy process), ``timing``, ``flops``, ``memory``, ``targets`` (comparisons),
``report`` (table).
"""
