"""Property: a damaged drpose checkpoint (truncated or flipped bytes, top-level keys dropped or retyped,
state-dict entries dropped, added, reshaped, retyped or NaN, another stage's checkpoint) either loads into a
model with finite weights or raises a ValueError naming the file. Profiles: tests/fuzzing.py."""

from __future__ import annotations

import copy
import io
import tempfile
from pathlib import Path

import numpy as np
import pytest
import torch
from hypothesis import example, given
from hypothesis import strategies as st

from drpose.checkpoints.stored import stored_config
from drpose.lit.loading import load_drpose

from conftest import TINY, compose
from fuzzing import check_file_contract, json_junk

SMALL = [*TINY, "predictor=mlp", "predictor.hidden=16", "predictor.stages=1", "refiner=sgct", "refiner.dim=8",
         "refiner.num_layers=1", "refiner.num_heads=2"]


@pytest.fixture(scope="module")
def seeds(tmp_path_factory) -> dict[str, dict]:
    """An exported refiner checkpoint, an exported predictor checkpoint and a Lightning predictor checkpoint."""
    from drpose.lit.build import drpose_module, predictor_module

    cfg = stored_config(compose("train", tmp_path_factory.mktemp("ckpt"), SMALL))
    torch.manual_seed(0)
    full = drpose_module(cfg).state_dict()
    pred = predictor_module(cfg).state_dict()
    return {
        "refiner": {"kind": "drpose", "cfg": cfg, "state_dict": full, "epoch": 0},
        "predictor": {"kind": "predictor", "cfg": cfg, "state_dict": pred, "epoch": 0},
        "lightning": {"hyper_parameters": {"cfg": cfg, "kind": "predictor"}, "state_dict": pred, "epoch": 0,
                      "global_step": 3, "pytorch-lightning_version": "2.6"},
    }


def _save(obj) -> bytes:
    buf = io.BytesIO()
    torch.save(obj, buf)
    return buf.getvalue()


_TENSOR_EDITS = ("drop", "add", "reshape", "nan", "inf", "int", "scalar", "string", "list")


@st.composite
def edits(draw):
    """A recipe: which seed, which edits (applied by :func:`apply`), and a bytes mutation or not."""
    seed = draw(st.sampled_from(["refiner", "refiner", "predictor", "lightning"]))
    steps = draw(st.lists(st.one_of(
        st.tuples(st.just("top"), st.sampled_from(["kind", "cfg", "state_dict", "hyper_parameters"]),
                  st.sampled_from(["drop", "junk", "other_kind"]), json_junk),
        st.tuples(st.just("tensor"), st.integers(0, 10**6), st.sampled_from(_TENSOR_EDITS), st.none()),
        st.tuples(st.just("cfg"), st.sampled_from(["predictor", "refiner", "diffusion", "data"]),
                  st.sampled_from(["drop", "junk", "rename"]), json_junk),
    ), min_size=0, max_size=3))
    flips = draw(st.booleans()) if steps else True
    return seed, steps, flips, draw(st.integers(0, 2**32 - 1))


def apply(seed: dict, steps) -> dict:
    ckpt = copy.copy(seed)
    ckpt["state_dict"] = dict(seed["state_dict"])
    for kind, key, op, junk in steps:
        if kind == "top":
            if op == "drop":
                ckpt.pop(key, None)
            elif op == "junk":
                ckpt[key] = junk
            else:
                ckpt["kind"] = "predictor" if ckpt.get("kind") == "drpose" else "drpose"
        elif kind == "tensor" and isinstance(ckpt.get("state_dict"), dict) and ckpt["state_dict"]:
            state = ckpt["state_dict"]
            name = sorted(state)[key % len(state)]
            value = state[name]
            if not isinstance(value, torch.Tensor) and op in ("reshape", "nan", "inf", "int"):
                continue  # an entry already replaced by a non-tensor
            if op == "drop":
                del state[name]
            elif op == "add":
                state[name + "_extra"] = torch.zeros(2)
            elif op == "reshape":
                state[name] = torch.zeros(value.numel() + 1)
            elif op in ("nan", "inf"):
                bad = value.clone().float()
                bad.view(-1)[0] = float(op)
                state[name] = bad
            elif op == "int":
                state[name] = value.to(torch.int64)
            else:
                state[name] = {"scalar": 3, "string": "w", "list": [1.0, 2.0]}[op]
        elif kind == "cfg" and isinstance(ckpt.get("cfg"), dict):
            cfg = dict(ckpt["cfg"])
            if op == "drop":
                cfg.pop(key, None)
            elif op == "junk":
                cfg[key] = junk
            elif isinstance(cfg.get(key), dict):
                cfg[key] = {**cfg[key], "name": "resnet"}
            ckpt["cfg"] = cfg
    return ckpt


def _check(loaded) -> None:
    module, cfg = loaded
    assert isinstance(cfg, dict)
    for name, tensor in module.state_dict().items():
        assert torch.isfinite(tensor).all(), f"{name}: non-finite weights loaded"


def _case(seeds, recipe) -> bytes:
    seed, steps, flips, rng = recipe
    raw = _save(apply(seeds[seed], steps))
    if flips:
        raw = _flip(raw, rng)
    return raw


def _flip(raw: bytes, rng: int) -> bytes:
    """Truncate, or flip a few bytes, at positions drawn from ``rng``."""
    gen = np.random.default_rng(rng)
    out = bytearray(raw)
    if gen.random() < 0.4:
        return bytes(out[: gen.integers(0, len(out))])
    for at in gen.integers(0, len(out), gen.integers(1, 4)):
        out[at] ^= int(gen.integers(1, 256))
    return bytes(out)


@given(edits())
@example(("refiner", [], True, 1))  # truncated
@example(("refiner", [("top", "state_dict", "drop", None)], False, 0))  # was KeyError: 'state_dict'
@example(("refiner", [("tensor", 0, "string", None)], False, 0))  # was AttributeError (str has no .shape)
@example(("refiner", [("tensor", 0, "nan", None)], False, 0))  # NaN weights loaded
@example(("refiner", [("cfg", "refiner", "rename", None)], False, 0))  # unknown model name
@example(("lightning", [("top", "kind", "other_kind", None)], False, 0))  # a predictor stage's checkpoint
def test_checkpoints_load_or_name_the_file(seeds, recipe) -> None:
    raw = _case(seeds, recipe)
    check_file_contract(raw, "refiner.ckpt", load_drpose, ValueError, _check)


def test_unmutated_seeds_load(seeds) -> None:
    with tempfile.TemporaryDirectory() as folder:
        for name, ckpt in seeds.items():
            (Path(folder) / f"{name}.ckpt").write_bytes(_save(ckpt))
            module, cfg = load_drpose(Path(folder) / f"{name}.ckpt")
            assert (module.refiner is None) == (name != "refiner")
