"""Exact ties in the auction baselines: the lower agent index wins, in both CBBA variants; and
the compiled stable sort SPIN ranks its anchors with, against numpy's.

Random positions never tie, so these place agents as mirror images about a slot: both are
at exactly the same distance from it (integer coordinates, so the float distances are equal too).
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

import spin_envs
from spin_policies.base import PolicyContext
from spin_policies.cbba import CbbaPolicy, LocalCbbaPolicy, auction_assign
from spin_policies.targets import stable_argsort

TARGET = np.array([[50.0, 50.0]])  # Tracking's slot 0 is at (59, 50), 9 to the target's right


def context(n: int) -> PolicyContext:
    return PolicyContext("tracking", n, 1, 8, 100.0, 15.0, tuple(f"agent_{i}" for i in range(n)))


def observations(positions: list[list[float]]) -> np.ndarray:
    pos = np.array(positions, dtype=np.float64)
    cfg = spin_envs.TrackingConfig(n_agents=len(pos))
    return spin_envs.build_observations(pos, np.zeros_like(pos), TARGET, cfg)


def assignment(policy: CbbaPolicy, positions: list[list[float]]) -> list[int]:
    policy.act_array(observations(positions))
    assert policy.assignment is not None
    return policy.assignment.tolist()


def test_auction_assign_ties_go_to_the_lower_indices() -> None:
    assert auction_assign(np.array([[-3.0, -5.0], [-3.0, -5.0]])).tolist() == [0, 1]  # agents tie on slot 0
    assert auction_assign(np.array([[-5.0, -5.0], [-5.0, -5.0]])).tolist() == [0, 1]  # ... and slots tie too
    # Three agents tie for one slot: the lowest takes it, the next the next-best slot.
    assert auction_assign(np.array([[-1.0, -2.0, -4.0]] * 3)).tolist() == [0, 1, 2]


@pytest.mark.parametrize("cls", [CbbaPolicy, LocalCbbaPolicy], ids=["auction", "local"])
@pytest.mark.parametrize("offset", [3.0, 7.0])  # 6 and 14 apart: both sense each other (radius 15)
def test_mirror_images_about_a_slot_go_to_the_lower_index(cls: type[CbbaPolicy], offset: float) -> None:
    above, below = [59.0, 50.0 + offset], [59.0, 50.0 - offset]
    # Whichever of the two mirror positions agent 0 has, it keeps slot 0.
    assert assignment(cls(context(2)), [above, below]) == [0, 1]
    assert assignment(cls(context(2)), [below, above]) == [0, 1]


def test_local_tie_between_two_holders_of_one_slot_goes_to_the_lower_index() -> None:
    policy = LocalCbbaPolicy(context(2))
    # 16 apart, out of each other's sensing range: both claim slot 0 at the same distance, 8.
    assert assignment(policy, [[59.0, 58.0], [59.0, 42.0]]) == [0, 0]
    # Now linked, still mirror images: each re-bids its held slot 0 at distance 3; agent 0 keeps it.
    assert assignment(policy, [[59.0, 53.0], [59.0, 47.0]]) == [0, 1]
    policy.reset()
    assert assignment(policy, [[59.0, 42.0], [59.0, 58.0]]) == [0, 0]
    assert assignment(policy, [[59.0, 47.0], [59.0, 53.0]]) == [0, 1]


def test_local_tie_is_settled_through_a_relay() -> None:
    # Agents 0 and 2 are mirror images about slot 0 (8 away) and cannot sense each other (16
    # apart); agent 1, 11 from the slot, senses both and relays agent 0's equal winning bid to
    # agent 2, which must then yield. Agent 1 sits on the axis, equally far from slots 1 and 2,
    # and takes the lower, slot 1; agent 2 then takes slot 2, its next best.
    positions = [[59.0, 58.0], [70.0, 50.0], [59.0, 42.0]]
    assert assignment(LocalCbbaPolicy(context(3)), positions) == [0, 1, 2]
    mirrored = [[59.0, 42.0], [70.0, 50.0], [59.0, 58.0]]  # agent 0 below: it still wins slot 0
    assert assignment(LocalCbbaPolicy(context(3)), mirrored)[0] == 0
    assert assignment(CbbaPolicy(context(3)), positions)[0] == 0


@given(
    st.lists(
        st.sampled_from([0.0, -0.0, 1.0, -1.0, 2.5, np.inf, -np.inf, np.nan]) | st.floats(-5, 5, width=32),
        min_size=0,
        max_size=40,
    )
)
def test_the_compiled_stable_argsort_is_numpys_stable_argsort(values: list[float]) -> None:
    keys = np.array(values, dtype=np.float64)
    np.testing.assert_array_equal(stable_argsort(keys), np.argsort(keys, kind="stable"))


def test_the_compiled_stable_argsort_keeps_equal_keys_in_index_order_and_nans_last() -> None:
    keys = np.array([3.0, np.nan, 1.0, 3.0, -0.0, 0.0, np.nan, 1.0])
    assert stable_argsort(keys).tolist() == [4, 5, 2, 7, 0, 3, 1, 6]
