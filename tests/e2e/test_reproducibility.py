"""The same config and seed give the same numbers, for both CMU protocols (ground-truth and detected 2D), and
results.json records what else they depend on (code version, threads, data files' digests)."""

from __future__ import annotations

import pytest
import torch

from conftest import compose

SHORT = ["experiment=cmu", "data.limit=160", "data.batch_size=64", "predictor.depth=1", "refiner.num_layers=1",
         "stages.predictor.max_epochs=1", "stages.refiner.max_epochs=1", "sampler.H=2", "sampler.K=2",
         "logger=none", "eval.figures=0", "trainer.enable_progress_bar=false"]


def _numbers(results: dict) -> dict:
    """The run's numbers; NaN (the smoothness metrics of a data.limit subset) as "nan", so that equal runs compare equal."""
    return {k: "nan" if v != v else v for k, v in results.items()
            if isinstance(v, (int, float, list)) and not k.startswith("training_wall")}


@pytest.mark.slow
@pytest.mark.parametrize("keypoints", ["gt", "detector"])
def test_same_seed_same_numbers(tmp_path, cmu_dir, keypoints):
    from drpose.cli.train import train
    from drpose.io import file_digest

    runs = [train(compose("train", tmp_path / f"run{i}", [*SHORT, f"data.keypoints={keypoints}",
                                                           f"paths.data_dir={cmu_dir.parent}"])) for i in range(2)]
    a, b = (_numbers(r) for r in runs)
    assert a == b and a["initial/mpjpe"] > 0
    assert runs[0]["selection"] == runs[1]["selection"]
    prov = runs[0]["provenance"]
    assert prov["threads"] == torch.get_num_threads() and prov["torch"] == torch.__version__
    path_2d = cmu_dir / f"data_2d_cmu_{keypoints}.npz"
    assert prov["data_files"][str(path_2d)] == file_digest(path_2d)
