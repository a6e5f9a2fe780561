"""The typed run settings each command reads once: types cast and checked, unknown keys and bad values
refused with the key named, the validation-only choices refused on the test split."""

from __future__ import annotations

import pytest

from drpose.errors import UserError
from drpose.settings import EvalSettings, SamplerSettings


def test_sampler_settings_cast_and_give_refine_its_keywords():
    s = SamplerSettings.from_config({"H": 4, "K": "3", "eta": 0, "stop": "val"})
    assert (s.H, s.K, s.eta, s.stop) == (4, 3, 0.0, "val") and isinstance(s.eta, float)
    kw = s.refine_kwargs()
    assert "stop" not in kw and kw["H"] == 4 and kw["method"] == "ddim"
    assert s.with_changes(K=10).K == 10 and s.K == 3  # frozen: a changed copy


@pytest.mark.parametrize(("node", "message"), [
    ({"HH": 2}, r"sampler: unknown keys \['HH'\]"),
    ({"H": 0}, r"sampler.H=0: expected a number >= 1"),
    ({"H": True}, r"sampler.H=True: expected a int"),
    ({"flip": "yes"}, r"sampler.flip='yes': expected a bool"),
    ({"K": "many"}, r"sampler.K='many': expected a int"),
    ({"stop": "best"}, r"sampler.stop=best: expected one of last, fit, val"),
])
def test_sampler_settings_refuse_bad_values(node, message):
    with pytest.raises(UserError, match=message):
        SamplerSettings.from_config(node)


def test_eval_settings_defaults_and_validation_only_choices():
    s = EvalSettings.from_config(None, {})
    assert (s.split, s.calibrate, s.smooth, s.figures) == ("test", "stored", "none", 0)
    assert s.sampler == SamplerSettings()
    with pytest.raises(UserError, match="eval.calibrate=fit fits on the validation split only"):
        EvalSettings.from_config({"calibrate": "fit"}, {})
    assert EvalSettings.from_config({"calibrate": "fit", "split": "val"}, {}).calibrate == "fit"
    with pytest.raises(UserError, match="eval.split=train: expected one of test, val"):
        EvalSettings.from_config({"split": "train"}, {})
    with pytest.raises(UserError, match="eval.smooth=yes"):
        EvalSettings.from_config({"smooth": "yes"}, {})
