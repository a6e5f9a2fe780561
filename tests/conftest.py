"""Shared test fixtures: the shared data folder and in-process Hydra composition of the entry points."""

from __future__ import annotations

import os
from pathlib import Path

import pytest
import torch

REPO = Path(__file__).resolve().parents[1]
CONF = REPO / "conf"

# At most 2 threads, shared among the pytest-xdist workers (make test runs 2): OpenMP threads beyond the cores
# spin against each other and slow every test down.
_WORKERS = int(os.environ.get("PYTEST_XDIST_WORKER_COUNT", "1"))
torch.set_num_threads(max(1, min(2, torch.get_num_threads()) // _WORKERS))
# Entry points run as subprocesses keep this count (their threads=auto leaves OMP_NUM_THREADS alone), so
# runs compared with each other never differ by a load-dependent thread count.
os.environ.setdefault("OMP_NUM_THREADS", str(torch.get_num_threads()))


def shared_dir() -> Path:
    return Path(os.environ.get("DRPOSE_SHARED", REPO.parent / "shared"))


@pytest.fixture
def cmu_dir() -> Path:
    path = shared_dir() / "data" / "cmu"
    if not (path / "data_3d_cmu.npz").is_file():
        pytest.skip(f"CMU benchmark not found at {path} (set DRPOSE_SHARED)")
    return path


def compose(config_name: str, tmp_path: Path, overrides: list[str]):
    """Compose an entry point's config as Hydra would, with every output under tmp_path."""
    from hydra import compose as hydra_compose
    from hydra import initialize_config_dir
    from hydra.core.global_hydra import GlobalHydra
    from hydra.core.hydra_config import HydraConfig
    from omegaconf import open_dict

    import drpose.cli.hydra_config  # noqa: F401

    GlobalHydra.instance().clear()
    with initialize_config_dir(config_dir=str(CONF), version_base="1.3"):
        cfg = hydra_compose(config_name=config_name, return_hydra_config=True, overrides=overrides)
    run_dir = tmp_path / f"{config_name}_run"
    with open_dict(cfg):
        cfg.hydra.runtime.output_dir = str(run_dir)
        cfg.hydra.job.num = 0
        cfg.paths.output_dir = str(run_dir)
        cfg.paths.log_dir = str(tmp_path / "outputs")
        cfg.paths.cache_dir = str(tmp_path / "cache")
    run_dir.mkdir(parents=True, exist_ok=True)
    HydraConfig.instance().set_config(cfg)
    return cfg


@pytest.fixture
def tiny_overrides() -> list[str]:
    """A configuration that trains both stages in seconds."""
    return list(TINY)


# Synthetic data of 160 training rows, one epoch per stage, two hypotheses and two steps.
TINY = (
    "data=synthetic", "data.train_clips=1", "data.val_clips=1", "data.test_clips=1",
    "data.generator.frames_per_clip=12", "data.batch_size=64",
    "stages.predictor.max_epochs=1", "stages.refiner.max_epochs=1",
    "sampler.H=2", "sampler.K=2", "logger=none", "eval.figures=1",
    "trainer.enable_progress_bar=false",
)


@pytest.fixture(scope="session")
def tiny_refiner_ckpt(tmp_path_factory) -> Path:
    """A refiner.ckpt trained by the TINY configuration (MLP predictor, shallow SGCT), once per session."""
    from drpose.cli.train import train

    tmp = tmp_path_factory.mktemp("tiny_refiner")
    cfg = compose("train", tmp, [*TINY, "predictor=mlp", "refiner=sgct", "refiner.num_layers=2"])
    return Path(train(cfg)["checkpoint"])


@pytest.fixture
def tiny_run(tiny_refiner_ckpt, tmp_path) -> Path:
    """A copy of the session's tiny training run folder (checkpoints, results.json) for one test: runs write
    beside the checkpoint (calibrated copies, stop sidecars), so no test sees another's files."""
    import shutil

    run = tiny_refiner_ckpt.parents[2]
    return Path(shutil.copytree(run, tmp_path / run.name))
