"""check_overrides: what Hydra could not apply, said in one line (in this process, as the entry points call it
after Hydra has failed)."""

from __future__ import annotations

import pytest

from drpose.cli.config_checks import check_overrides
from drpose.errors import UserError


def test_an_unknown_key_names_its_parent_and_the_parents_options():
    with pytest.raises(UserError) as err:
        check_overrides("train", ["data.roots=/x", "seed=3"])
    text = str(err.value)
    assert text.startswith("data.roots is not an option of data; its options: ")
    assert "batch_size" in text.split("its options: ")[1].split(", ")  # a key of conf/data/_base.yaml
    assert text.endswith("(to add a new key anyway: +data.roots=<value>)")


def test_an_unknown_top_level_key_and_an_unknown_group_option():
    with pytest.raises(UserError, match=r"^nonsense is not an option; its options: .*ckpt_path"):
        check_overrides("eval", ["nonsense=1"])
    with pytest.raises(UserError, match="predictor.*nope") as err:
        check_overrides("train", ["predictor=nope"])
    assert "dcgct" in str(err.value)  # Hydra's list of the group's options, on one line
    assert "\n" not in str(err.value)


def test_good_overrides_and_hydra_flags_pass():
    assert check_overrides("train", ["seed=3", "hydra.run.dir=/tmp/x"]) is None
    assert check_overrides("train", ["--cfg", "job", "data.roots=/x"]) is None  # left to Hydra
