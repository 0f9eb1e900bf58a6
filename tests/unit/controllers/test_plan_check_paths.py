"""The plan check's two paths (one state as Python floats, a plan as arrays) give the same verdicts."""

import numpy as np
import pytest

from controllers.plan_check import PlanCheck, _cos_tilt_scalar, cos_tilt
from uav_perception_env.presets import quad_x


@pytest.mark.parametrize("which", ["plan", "state", "recovered"])
def test_one_state_and_a_plan_of_it_get_the_same_verdict(which):
    pf = quad_x()
    env = getattr(PlanCheck(), which)
    rng = np.random.default_rng(1)
    verdicts = set()
    for i in range(3000):
        x = rng.normal(size=17) * rng.choice([0.1, 1.0, 5.0, 20.0])
        x[3:7] = rng.normal(size=4) * rng.choice([1e-7, 1.0, 3.0])
        if i % 40 == 0:
            x[rng.integers(17)] = rng.choice([np.nan, np.inf, -np.inf])
        one = env.violation(pf, x)
        assert one == env.violation(pf, x[None, :]) == env.violation(pf, np.tile(x, (4, 1)))
        verdicts.add(one.split(" ")[0])
    # every branch was taken
    assert {"", "non-finite", "speed", "body", "tilt"} <= verdicts


def test_scalar_cos_tilt_is_the_array_one_to_the_bit():
    rng = np.random.default_rng(2)
    q = rng.normal(size=(2000, 4)) * rng.choice([1e-7, 1.0, 3.0], size=(2000, 1))
    x = np.zeros((2000, 17))
    x[:, 3:7] = q
    assert np.array_equal(cos_tilt(x), [_cos_tilt_scalar(row.tolist()) for row in q])
