"""The scenario interface: what differs between Tracking, Coverage and MultiGoal.

A scenario is a small stateless object in the VMAS manner: it samples a task (the
targets and any path parameters) from the env's generator, says where the targets
are at step ``t``, and computes the shaped team reward from the true state.
"""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np
from numpy.typing import NDArray

from spin_envs.config import WorldConfig

FloatArray = NDArray[np.float64]


class Scenario:
    """Base class of the three scenarios.

    Attributes:
        name: Short name used by metrics and policies (``"tracking"`` …).
        config_cls: The scenario's frozen config dataclass.
    """

    name: ClassVar[str]
    config_cls: ClassVar[type[WorldConfig]]

    def n_targets(self, cfg: WorldConfig) -> int:
        """Number of target points ``M`` in observations and ``state()``."""
        raise NotImplementedError

    def sample_task(self, rng: np.random.Generator, cfg: WorldConfig) -> dict[str, Any]:
        """Draw the episode's task parameters from the env's generator."""
        raise NotImplementedError

    def task_from_targets(self, targets: FloatArray, task: dict[str, Any], cfg: WorldConfig) -> dict[str, Any]:
        """A task whose targets at ``t = 0`` are ``targets`` ``(M, 2)`` (used by ``reset`` options)."""
        return {**task, "targets": np.array(targets, dtype=np.float64)}

    def targets_at(self, task: dict[str, Any], t: int, cfg: WorldConfig) -> FloatArray:
        """Target points ``(M, 2)`` at step ``t`` (static by default)."""
        return task["targets"]

    def task_metric(self, positions: FloatArray, targets: FloatArray, cfg: WorldConfig) -> float:
        """The primary metric of SPEC §3 on the true state."""
        raise NotImplementedError

    def reward(self, positions: FloatArray, targets: FloatArray, cfg: WorldConfig) -> float:
        """Shaped team reward, shared by every agent (see the scenario docstring)."""
        raise NotImplementedError


def nearest_distances(positions: FloatArray, points: FloatArray) -> FloatArray:
    """Distance ``(N,)`` from each position to its nearest point of ``points`` ``(M, 2)``."""
    diff = positions[:, None, :] - points[None, :, :]
    return np.sqrt(np.einsum("nmk,nmk->nm", diff, diff)).min(axis=1)


#: The parts of each env's docstring page that all scenarios share.
COMMON_DOC = """
    ## Action Space
    ``Box(0, 1, (5,), float32)`` per agent, order ``[hold, left, right, down, up]``;
    acceleration ``u = (right − left, up − down)``; ``hold`` does not move the agent.
    Finite values outside ``[0, 1]`` are clipped (``strict_actions=True`` raises).

    ## Observation Space
    ``Box(float32, (4 + 2M + 3·k_max,))`` in raw arena units: own position (2), own
    velocity (2), targets relative to the agent (2M), up to ``k_max`` nearest peers
    within ``sense_radius`` relative to the agent (2·k_max, nearest first, zero-padded),
    peer mask (k_max).

    ## Starting State
    Rejection sampling, uniform in ``[2, L − 2]²``, centre distance ≥ 4, velocities 0;
    or a given state through ``reset(options={"positions", "velocities", "targets"})``.

    ## Episode End
    No termination; every agent is truncated after ``max_cycles`` (120) steps.

    ## Arguments
    Every field of the scenario's config dataclass, as a keyword
    (``spin_envs.make(id, n_agents=25, reward_mode="zero")``), plus ``render_mode``.

    ## Version History
    * v0: initial release, the paper's defaults.
"""
