"""The composed Hydra configs: each value has one source (data/_base, the noise table, the stage-1 settings),
old checkpoints' stored configs are read in today's keys, and nothing in src/ or conf/ cites the spec."""

from __future__ import annotations

import re

import pytest
import yaml
from hydra.errors import ConfigCompositionException
from omegaconf import OmegaConf

from conftest import CONF, REPO, compose

DATA_OPTIONS = ("3dhp", "cmu", "h36m", "mocap", "synthetic")
# The loader keys of every DataModule, as the five data files held them before conf/data/_base.yaml.
LOADER = {"batch_size": 512, "eval_batch_size": None, "num_workers": 0, "flip_train": True, "stride": 1,
          "test_stride": 1, "limit": None}


def _defaults(option: str) -> list:
    return yaml.safe_load((CONF / "data" / f"{option}.yaml").read_text())["defaults"]


@pytest.mark.parametrize("option", DATA_OPTIONS)
def test_data_options_include_base(tmp_path, option):
    defaults = _defaults(option)
    assert defaults[0] == "_base" and defaults[-1] == "_self_"  # the option's own values win
    own = yaml.safe_load((CONF / "data" / f"{option}.yaml").read_text())
    assert not set(LOADER) & set(own)  # the loader keys live in _base only
    cfg = compose("train", tmp_path, [f"data={option}"])
    data = OmegaConf.to_container(cfg.data)
    assert {k: data[k] for k in LOADER} == LOADER
    # `_base` lands in the data package, not at the root of the config.
    assert not set(LOADER) & set(cfg) and "_base" not in cfg and "_base" not in cfg.data


def test_base_values_are_overridable_per_experiment(tmp_path):
    cfg = compose("train", tmp_path, ["experiment=cmu"])
    assert (cfg.data.stride, cfg.data.test_stride, cfg.data.batch_size) == (4, 1, 512)
    cfg = compose("train", tmp_path, ["data=h36m", "data.batch_size=64"])
    assert cfg.data.batch_size == 64 and cfg.data.eval_batch_size is None


def test_pinned_dataset_keys(tmp_path):
    """A few values fixed by the datasets' documentation (data/cmu/README.md, the Human3.6M protocol)."""
    cmu = compose("train", tmp_path, ["data=cmu"]).data
    assert list(cmu.train_subjects) == ["CMU35", "CMU49", "CMU02-cc", "CMU05-cc", "CMU06-cc"]
    assert list(cmu.test_subjects) == ["CMU01", "CMU11", "CMU01-cc"]
    assert (cmu.keypoints, cmu.units, cmu._target_) == ("detector", "mm", "drpose.data.cmu.CMUDataModule")
    h36m = compose("train", tmp_path, ["data=h36m"]).data
    assert list(h36m.train_subjects) == ["S1", "S5", "S6", "S7", "S8"]
    assert list(h36m.test_subjects) == ["S9", "S11"] and h36m.units == "m"
    assert list(compose("train", tmp_path, ["data=3dhp"]).data.test_subjects) == [f"TS{i}" for i in range(1, 7)]


@pytest.mark.parametrize("option", ("synthetic", "mocap"))
def test_noise_table_has_one_source(tmp_path, option):
    from dataclasses import asdict

    from drpose.data.detector_noise import DetectorNoiseConfig

    assert "noise_config: detector" in [f if isinstance(f, str) else f"{next(iter(f))}: {next(iter(f.values()))}"
                                        for f in _defaults(option)]
    noise = OmegaConf.to_container(compose("train", tmp_path, [f"data={option}"]).data.noise_config)
    assert noise == {k: list(v) if isinstance(v, tuple) else v for k, v in asdict(DetectorNoiseConfig()).items()}
    # The CMU README's error model: 4-8 px per joint, wrists largest, 0.8 frame correlation, 1% outliers of 30 px.
    sigma = noise["sigma_px"]
    assert len(sigma) == 17 and min(sigma) == 4.0 and max(sigma) == sigma[13] == sigma[16] == 8.0
    assert (noise["frame_correlation"], noise["p_outlier"], noise["sigma_outlier_px"]) == (0.8, 0.01, 30.0)
    # A single value is still overridable on the command line.
    cfg = compose("train", tmp_path, [f"data={option}", "data.noise_config.p_outlier=0"])
    assert cfg.data.noise_config.p_outlier == 0 and list(cfg.data.noise_config.sigma_px) == sigma


def test_no_copy_of_the_noise_table_in_conf():
    hits = [str(p.relative_to(REPO)) for p in CONF.rglob("*.yaml") if "sigma_px" in p.read_text()]
    assert hits == []


@pytest.mark.parametrize("predictor, loss", [("dcgct", "weighted_mpjpe"), ("htnet", "mpjpe"), ("mlp", "mpjpe")])
def test_stage_one_settings_per_predictor(tmp_path, predictor, loss):
    cfg = compose("train", tmp_path, [f"predictor={predictor}"])
    assert cfg.stages.predictor.loss == loss and cfg.stages.predictor.ckpt is None
    assert not {"ckpt", "loss", "inference_chunk"} & set(cfg.predictor)  # architecture only
    cfg = compose("train", tmp_path, [f"predictor={predictor}", "stages.predictor.loss=weighted_mpjpe",
                                      "stages.predictor.ckpt=/some/predictor.ckpt"])
    assert (cfg.stages.predictor.loss, cfg.stages.predictor.ckpt) == ("weighted_mpjpe", "/some/predictor.ckpt")


def test_old_predictor_ckpt_switch_is_refused(tmp_path):
    with pytest.raises(ConfigCompositionException, match="predictor.ckpt"):
        compose("train", tmp_path, ["predictor.ckpt=/some/predictor.ckpt"])


@pytest.mark.parametrize("entry", ("train", "eval", "predict"))
def test_sampler_method_key(tmp_path, entry):
    extra = {"train": [], "eval": ["ckpt_path=x.ckpt"], "predict": ["ckpt_path=x.ckpt", "input=a.json"]}[entry]
    cfg = compose(entry, tmp_path, extra)
    assert cfg.sampler.method == "ddim" and "sampler" not in cfg.sampler
    assert not any("inference_chunk" in g for g in (cfg.get("predictor") or {}, cfg.get("refiner") or {}))


def _old_style(cfg: dict) -> dict:
    """A resolved config in the keys drpose stored before issue 11 (predictor.ckpt/loss, sampler.sampler)."""
    old = {**cfg, "predictor": {**cfg["predictor"], "ckpt": None, "loss": cfg["stages"]["predictor"]["loss"],
                                "inference_chunk": 4096}}
    old["stages"] = {**cfg["stages"], "predictor": {"max_epochs": 1, "loss": cfg["stages"]["predictor"]["loss"]}}
    sampler = dict(cfg["sampler"])
    sampler["sampler"] = sampler.pop("method")
    old["sampler"] = sampler
    old["optim"] = {k: v for k, v in cfg["optim"].items() if not k.startswith("_")}  # no _target_ / _partial_
    return old


def test_upgrade_stored_cfg_renames_old_keys():
    from drpose.checkpoints.stored import upgrade_config

    old = {"predictor": {"name": "dcgct", "ckpt": None, "loss": "weighted_mpjpe", "dim": 160},
           "stages": {"predictor": {"max_epochs": 5, "loss": "weighted_mpjpe"}, "refiner": {"max_epochs": 10}},
           "sampler": {"sampler": "ddim", "H": 10}, "optim": {"lr": 1e-3, "amsgrad": True}}
    new = upgrade_config(old)
    assert new["predictor"] == {"name": "dcgct", "dim": 160}
    assert new["stages"]["predictor"] == {"max_epochs": 5, "loss": "weighted_mpjpe", "ckpt": None}
    assert new["stages"]["refiner"] == {"max_epochs": 10}
    assert new["sampler"] == {"method": "ddim", "H": 10}
    assert new["optim"] == {"_target_": "drpose.lit.common.PublishedAdam", "_partial_": True, "lr": 1e-3, "amsgrad": True}
    assert old["predictor"]["ckpt"] is None and old["sampler"]["sampler"] == "ddim"  # the input is not changed
    assert upgrade_config(new) == new  # today's keys pass through unchanged


def test_checkpoint_with_old_keys_loads(tmp_path):
    import torch

    from drpose.checkpoints.files import save_checkpoint
    from drpose.checkpoints.stored import stored_config
    from drpose.lit.build import drpose_module
    from drpose.lit.drpose_module import sampler_kwargs
    from drpose.lit.loading import load_drpose

    cfg = stored_config(compose("train", tmp_path, ["predictor=mlp", "refiner=sgct", "refiner.num_layers=1"]))
    del cfg["stages"]["predictor"]["loss_by_predictor"]
    module = drpose_module(cfg)
    path = tmp_path / "old_refiner.ckpt"
    save_checkpoint({"kind": "drpose", "cfg": _old_style(cfg), "state_dict": module.state_dict()}, path)
    loaded, stored = load_drpose(path)
    assert stored["predictor"] == {**cfg["predictor"], "inference_chunk": 4096}  # no ckpt, no loss
    assert stored["stages"]["predictor"]["ckpt"] is None and stored["sampler"]["method"] == "ddim"
    assert loaded.predictor.inference_chunk == 4096  # an old stored argument still reaches the model
    assert sampler_kwargs(loaded.sampler)["method"] == "ddim"
    assert stored["optim"]["_target_"] == "drpose.lit.common.PublishedAdam"  # old optim: the published Adam
    for key, value in module.state_dict().items():
        assert torch.equal(loaded.state_dict()[key], value), key


def test_nothing_in_src_or_conf_cites_the_spec():
    """The spec is not part of the repository: cite the paper or docs/ (docs/method.md) instead."""
    word = re.compile(r"\bSPEC\b")
    hits = [f"{p.relative_to(REPO)}:{i}" for root in ("src", "conf") for p in sorted((REPO / root).rglob("*"))
            if p.is_file() and p.suffix in (".py", ".yaml", ".md", ".txt", ".json") and "egg-info" not in str(p)
            for i, line in enumerate(p.read_text(errors="replace").splitlines(), 1) if word.search(line)]
    assert hits == []


def test_method_citations_name_existing_sections():
    """Every ``docs/method.md#<section>`` cited in the repository is a heading of docs/method.md (GitHub slugs)."""
    headings = [ln.lstrip("#").strip() for ln in (REPO / "docs" / "method.md").read_text().splitlines()
                if ln.startswith("#")]
    slugs = {re.sub(r"[^a-z0-9 -]", "", h.lower()).replace(" ", "-") for h in headings}
    cited = {(str(p.relative_to(REPO)), m) for root in ("src", "conf", "tests", "docs") for p in (REPO / root).rglob("*")
             if p.is_file() and p.suffix in (".py", ".yaml", ".md")
             for m in re.findall(r"method\.md#([a-z0-9-]+)", p.read_text(errors="replace"))}
    assert len(cited) > 40  # the citations exist at all
    assert sorted(c for c in cited if c[1] not in slugs) == []


@pytest.mark.parametrize("option", DATA_OPTIONS)
def test_every_dataset_shuffles_with_the_run_seed(tmp_path, option):
    """The training-batch order follows the run's seed for every dataset (it was fixed at 1 for cmu, h36m and
    3dhp, so their seeds differed only in the initialisation and the diffusion noise)."""
    assert "seed" not in yaml.safe_load((CONF / "data" / f"{option}.yaml").read_text())  # one source: _base
    for seed in (1, 7):
        assert compose("train", tmp_path, [f"data={option}", f"seed={seed}"]).data.seed == seed


def test_a_run_folder_names_its_refiner_else_its_predictor(tmp_path):
    from drpose.checkpoints.files import resolve_checkpoint

    run = tmp_path / "run"
    (run / "checkpoints" / "predictor").mkdir(parents=True)
    with pytest.raises(FileNotFoundError, match="no checkpoints/refiner/refiner.ckpt or"):
        resolve_checkpoint(run)
    (run / "checkpoints" / "predictor" / "predictor.ckpt").write_bytes(b"x")
    assert resolve_checkpoint(run).name == "predictor.ckpt"
    (run / "checkpoints" / "refiner").mkdir()
    (run / "checkpoints" / "refiner" / "refiner.ckpt").write_bytes(b"x")
    assert resolve_checkpoint(run).name == "refiner.ckpt"
    with pytest.raises(FileNotFoundError, match="no such checkpoint file"):
        resolve_checkpoint(tmp_path / "nothing.ckpt")


def test_a_stored_config_that_cannot_be_read_is_the_files_fault(tmp_path):
    from drpose.checkpoints.stored import read_stored
    from drpose.errors import UserError

    raw = {"cfg": {"predictor": {"name": "mlp"}, "stages": "not a mapping"}, "state_dict": {}}
    with pytest.raises(UserError, match="its stored config cannot be read"):
        read_stored(raw, tmp_path / "odd.ckpt")
    with pytest.raises(UserError, match="checkpoint kind 'other'"):
        read_stored({**raw, "kind": "other"}, tmp_path / "odd.ckpt")
