"""FitConfig overrides (``--set PATH=VALUE`` of the benchmarks)."""

import pytest

from smplify.errors import ConfigError
from smplify.fitting.config import FitConfig, apply_overrides


def test_overrides_set_nested_fields_with_their_types():
    c = apply_overrides(FitConfig(), ["hypotheses.depth_search=4", "stages.3.max_iters=20",
                                      "hypotheses.yaws_deg=0,180", "priors.capsules=false",
                                      "optimizer.ftol=3e-3", "hypotheses.stage_keep=0,4,0,1"])
    assert c.hypotheses.depth_search == 4 and c.stages[3].max_iters == 20
    assert c.stages[:3] == FitConfig().stages[:3] and c.stages[3].name == "stage4"
    assert c.hypotheses.yaws_deg == (0.0, 180.0) and c.priors.capsules is False
    assert c.optimizer.ftol == pytest.approx(3e-3) and c.hypotheses.stage_keep == (0, 4, 0, 1)
    assert FitConfig().hypotheses.depth_search == 0  # the default is untouched


def test_fixed_shape_override_takes_names():
    held = apply_overrides(FitConfig(), ["fixed_shape=waist_to_hip, neck_length"]).fixed_shape
    assert held == ("waist_to_hip", "neck_length")
    assert apply_overrides(FitConfig(), ["fixed_shape="]).fixed_shape == ()
    assert apply_overrides(FitConfig(fixed_shape=()), ["fixed_shape=default"]).fixed_shape is None


def test_overrides_reach_entries_of_plain_tuples():
    # one yaw of the hypotheses, one joint's data weight (a (name, weight) pair in a tuple)
    c = apply_overrides(FitConfig(), ["hypotheses.yaws_deg.1=45", "data.joint_weights.1.1=1"])
    assert c.hypotheses.yaws_deg == (0.0, 45.0, 180.0, 270.0)
    assert c.data.joint_weights[1] == ("thorax", 1.0)
    assert c.data.joint_weights[2:] == FitConfig().data.joint_weights[2:]


@pytest.mark.parametrize("item, msg", [("hypotheses.foo=1", "no setting 'foo'"),
                                       ("stages.9.max_iters=1", "index below"),
                                       ("hypotheses.yaws_deg.x=1", "index below"),
                                       ("priors.capsules=maybe", "true or false"),
                                       ("hypotheses.depth_search=x", "invalid literal"),
                                       ("hypotheses.depth_search", "PATH=VALUE"),
                                       ("hypotheses.depth_search=-1", "must be >= 0")])
def test_bad_overrides_say_what_is_wrong(item, msg):
    with pytest.raises(ConfigError, match=msg):
        apply_overrides(FitConfig(), [item])
