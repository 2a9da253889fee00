"""Per-scenario constants of the policies: the scenario's own, else those of its target kind.

The scenarios here are not registered (so that no other test sees them); ``per_scenario``
only needs the scenario object.
"""

from __future__ import annotations

import numpy as np
import pytest

import spin_envs
from spin_envs.config import WorldConfig
from spin_envs.scenarios.base import MetricInfo, Scenario
from spin_policies.apf import ApfConfig, ApfGains
from spin_policies.base import per_scenario
from spin_policies.cbba import CbbaConfig
from spin_policies.lloyd import LloydConfig
from spin_policies.targets import assign_goals, ranked_anchor_goals, ring_slots_multigoal, tracking_ring


def _scenario(name: str, kind: str) -> Scenario:
    cls = type(
        f"Unregistered{kind.capitalize()}",
        (Scenario,),
        {"name": name, "config_cls": WorldConfig, "metric": MetricInfo("m", name, "m", "min"), "target_kind": kind},
    )
    return cls()


@pytest.mark.parametrize("kind", ["target", "goal", "anchor"])
def test_built_in_scenarios_get_their_own_constants(kind: str) -> None:
    built_in = next(s for s in spin_envs.scenario_names()[:3] if spin_envs.get_scenario(s).target_kind == kind)
    scenario = spin_envs.get_scenario(built_in)
    assert per_scenario(ApfConfig().by_scenario(), scenario, "ApfConfig") is getattr(ApfConfig(), built_in)
    assert per_scenario(CbbaConfig().by_scenario(), scenario, "CbbaConfig") is getattr(CbbaConfig(), built_in)


def test_a_scenario_without_its_own_takes_those_of_its_target_kind() -> None:
    custom = ApfConfig(multi_goal=ApfGains(0.5, 1.0, 0.5, 0.1))
    assert per_scenario(custom.by_scenario(), _scenario("patrol", "goal"), "ApfConfig") == ApfGains(0.5, 1.0, 0.5, 0.1)
    assert per_scenario(ApfConfig().by_scenario(), _scenario("chase", "target"), "ApfConfig") == ApfConfig().tracking
    assert (
        per_scenario(CbbaConfig().by_scenario(), _scenario("spread", "anchor"), "CbbaConfig") == CbbaConfig().coverage
    )
    lloyd = LloydConfig(tracking_sigma=3.0)
    assert per_scenario(lloyd.sigmas(), _scenario("chase", "target"), "LloydConfig") == 3.0
    assert per_scenario(lloyd.sigmas(), _scenario("patrol", "goal"), "LloydConfig") == 6.0
    # An entry named after the scenario wins over the kind's.
    assert per_scenario(lloyd.sigmas(), spin_envs.get_scenario("multi_goal"), "LloydConfig") == 6.0


def test_no_constants_for_a_kind_is_a_clear_error() -> None:
    with pytest.raises(ValueError, match="LloydConfig has no constants for scenario 'spread'.*'anchor'"):
        per_scenario(LloydConfig().sigmas(), _scenario("spread", "anchor"), "LloydConfig")


def test_goal_rule_by_target_kind_is_the_paper_rule_bit_for_bit() -> None:
    rng = np.random.default_rng(0)
    x = rng.uniform(0, 100, (12, 2))
    one = rng.uniform(0, 100, (12, 1, 2))
    three = rng.uniform(0, 100, (12, 3, 2))
    np.testing.assert_array_equal(assign_goals("target", x, one, 9.0), tracking_ring(one[:, 0, :], 12, 9.0))
    np.testing.assert_array_equal(assign_goals("goal", x, three, 6.5), ring_slots_multigoal(x, three, 6.5))
    np.testing.assert_array_equal(assign_goals("anchor", x, three, 0.0), ranked_anchor_goals(x, three))
    # One point of either kind: every agent has it nearest, the ring around it.
    np.testing.assert_allclose(ring_slots_multigoal(x, one, 9.0), tracking_ring(one[:, 0, :], 12, 9.0), atol=1e-12)
    with pytest.raises(ValueError, match="target_kind='beacon' is invalid"):
        assign_goals("beacon", x, three, 1.0)
