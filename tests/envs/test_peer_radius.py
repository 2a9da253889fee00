"""The sensing radius is inclusive: a peer exactly at ``sense_radius`` is seen, one just beyond is not.

Every offset is axis-aligned between coordinates that are exact in binary, so the squared
distance is exactly ``sense_radius²`` and no rounding decides the outcome. Both neighbour
searches are covered: the dense scan of small swarms and the cell grid above ``DENSE_MAX``.
"""

from __future__ import annotations

import numpy as np
import pytest

import spin_envs
from spin_envs.kernels import DENSE_MAX


def _peer_slots(env_id: str, positions: np.ndarray, **config: float) -> tuple[np.ndarray, np.ndarray]:
    """Reset an env at ``positions`` and return every agent's ``(peer offsets (N, k, 2), mask (N, k))``."""
    n = len(positions)
    env = spin_envs.make(env_id, n_agents=n, **config).unwrapped
    obs = env.reset_arrays(seed=0, options={"positions": positions})
    lay = env.layout
    k = env.config.k_max
    return obs[:, lay["peers"]].reshape(n, k, 2), obs[:, lay["peer_mask"]]


def _pair(offset: float) -> np.ndarray:
    """Agent 0 at (40, 50), agent 1 ``offset`` to its right, agent 2 far from both."""
    return np.array([[40.0, 50.0], [40.0 + offset, 50.0], [90.0, 90.0]])


@pytest.mark.parametrize("env_id", ["tracking", "multi_goal"])
def test_a_peer_exactly_at_the_sense_radius_is_seen(env_id: str) -> None:
    """Inclusive radius: ``d == sense_radius`` is in range, in both directions of the pair."""
    peers, mask = _peer_slots(env_id, _pair(15.0))
    assert mask[0].tolist() == [1.0] + [0.0] * 7
    assert mask[1].tolist() == [1.0] + [0.0] * 7
    np.testing.assert_array_equal(peers[0, 0], [15.0, 0.0])
    np.testing.assert_array_equal(peers[1, 0], [-15.0, 0.0])
    assert not mask[2].any()


def test_a_peer_one_ulp_beyond_the_radius_is_not_seen() -> None:
    """Just beyond the radius: no peer, and the slot stays zero-padded."""
    beyond = np.nextafter(55.0, np.inf) - 40.0
    assert beyond > 15.0
    peers, mask = _peer_slots("tracking", _pair(beyond))
    assert not mask.any()
    assert not peers.any()


def test_a_peer_one_ulp_inside_the_radius_is_seen() -> None:
    inside = np.nextafter(55.0, 0.0) - 40.0
    assert inside < 15.0
    _, mask = _peer_slots("tracking", _pair(inside))
    assert mask[0, 0] == 1.0 and mask[1, 0] == 1.0


@pytest.mark.parametrize(
    ("radius", "seen"),
    [(10.0, True), (float(np.nextafter(10.0, np.inf)), True), (float(np.nextafter(10.0, 0.0)), False)],
    ids=["at", "above", "below"],
)
def test_the_radius_comes_from_the_config(radius: float, seen: bool) -> None:
    """A pair 10 apart with ``sense_radius`` at 10, one ulp above and one ulp below."""
    _, mask = _peer_slots("coverage", _pair(10.0), sense_radius=radius)
    assert bool(mask[0, 0]) is seen and bool(mask[1, 0]) is seen


def _lattice(side: int, spacing: float) -> np.ndarray:
    axis = spacing * (1.0 + np.arange(side))
    return np.array([[x, y] for x in axis for y in axis])


def _lattice_neighbours(side: int) -> np.ndarray:
    """Axis neighbours of each point of a ``side × side`` lattice (2 in a corner, 3 on an edge, 4 inside)."""
    ix, iy = np.divmod(np.arange(side * side), side)
    return (ix > 0).astype(int) + (ix < side - 1) + (iy > 0) + (iy < side - 1)


@pytest.mark.parametrize("side", [3, 9], ids=["dense", "grid"])
@pytest.mark.parametrize(
    ("radius", "expect_axis_neighbours"),
    [(10.0, True), (float(np.nextafter(10.0, 0.0)), False)],
    ids=["at", "below"],
)
def test_a_lattice_at_the_radius_sees_exactly_its_axis_neighbours(
    side: int, radius: float, expect_axis_neighbours: bool
) -> None:
    """A lattice of spacing 10 with ``sense_radius = 10``: each agent sees its 2–4 axis neighbours
    (exactly at the radius) and not the diagonal ones (14.1 away); one ulp less and it sees none.
    ``side = 9`` (81 agents) takes the cell-grid search, ``side = 3`` the dense scan."""
    positions = _lattice(side, 10.0)
    assert (len(positions) > DENSE_MAX) == (side == 9)
    peers, mask = _peer_slots("tracking", positions, sense_radius=radius, k_max=6)
    counts = mask.sum(axis=1)
    expected = _lattice_neighbours(side) if expect_axis_neighbours else np.zeros(side * side, int)
    np.testing.assert_array_equal(counts, expected)
    seen = peers[mask > 0]
    if expect_axis_neighbours:
        # every seen offset is one axis step of exactly 10
        np.testing.assert_array_equal(np.sort(np.abs(seen), axis=1), np.tile([0.0, 10.0], (len(seen), 1)))


@pytest.mark.parametrize("n", [3, DENSE_MAX + 17], ids=["dense", "grid"])
def test_nearest_peers_helper_is_inclusive_too(n: int) -> None:
    """``spin_envs.core.nearest_peers`` (what the policies' neighbour code mirrors) includes the radius."""
    # a lattice of spacing 6: agent 1 is 6 to the right of agent 0, the radius below
    x = np.array([[5.0 + 6.0 * (i % 16), 5.0 + 6.0 * (i // 16)] for i in range(n)])
    for radius, expect in ((6.0, True), (float(np.nextafter(6.0, 0.0)), False)):
        index, mask = spin_envs.core.nearest_peers(x, radius, 4, arena_size=100.0)
        assert bool(mask[0].any() and 1 in index[0][mask[0]]) is expect


def test_equidistant_peers_at_the_radius_fill_the_slots_in_index_order() -> None:
    """Four peers all exactly at the radius and only two slots: the two lowest indices, in index order."""
    centre = [50.0, 50.0]
    positions = np.array([[50.0, 65.0], [35.0, 50.0], centre, [65.0, 50.0], [50.0, 35.0], [90.0, 90.0]])
    peers, mask = _peer_slots("tracking", positions, k_max=2)
    assert mask[2].tolist() == [1.0, 1.0]
    np.testing.assert_array_equal(peers[2], [[0.0, 15.0], [-15.0, 0.0]])  # agents 0 and 1
    # a nearer peer goes first whatever its index
    positions[5] = [50.0, 56.0]
    peers, mask = _peer_slots("tracking", positions, k_max=2)
    np.testing.assert_array_equal(peers[2], [[0.0, 6.0], [0.0, 15.0]])  # agent 5, then agent 0


def test_relative_entries_are_the_other_point_minus_the_agent() -> None:
    """Targets and peers are seen relative to the agent: ``target − x`` and ``x_j − x``."""
    env = spin_envs.make("multi_goal", n_agents=2, k_max=1).unwrapped
    goals = [[10.0, 20.0], [90.0, 30.0], [50.0, 95.0]]
    obs = env.reset_arrays(seed=0, options={"positions": [[40.0, 50.0], [48.0, 56.0]], "targets": goals})
    lay = env.layout
    np.testing.assert_array_equal(obs[0, lay["targets"]], [-30.0, -30.0, 50.0, -20.0, 10.0, 45.0])
    np.testing.assert_array_equal(obs[1, lay["targets"]], [-38.0, -36.0, 42.0, -26.0, 2.0, 39.0])
    np.testing.assert_array_equal(obs[0, lay["peers"]], [8.0, 6.0])
    np.testing.assert_array_equal(obs[1, lay["peers"]], [-8.0, -6.0])
    np.testing.assert_array_equal(obs[:, lay["position"]], [[40.0, 50.0], [48.0, 56.0]])
