"""The trainer's TorchRL modules: the probabilistic actor around :mod:`mappo_training.actor`, and the critic.

Actor (:func:`make_actor`): the plain-torch network of :mod:`mappo_training.actor`
``obs (…, N, obs_dim) → (loc, scale) (…, N, 5)`` as a ``TensorDictModule`` inside a
``ProbabilisticActor`` with a ``TanhNormal`` over ``[0, 1]`` (log-probabilities under
``("agents", "action_log_prob")``).

Critic (:class:`CriticNet`): centralised on ``state()``, and independent of ``N``: each
agent's position, velocity and offsets to every target are embedded by one shared layer,
and the team enters the value MLP as the mean and max of those embeddings over agents
(with the targets and ``t/T``), so one critic trains at one ``N`` and runs at another.
Without agent credit it returns one team value broadcast to every agent ``(…, N, 1)`` (as
in the paper's MAPPO baseline; docs/mappo.md); with ``per_agent=True`` (agent credit, see
``TrainConfig.agent_credit``) the MLP also takes the agent's own embedding and scaled
observation and returns one value per agent. Its input is scaled by the actor's
:class:`~mappo_training.actor.FixedScale`.
"""

from __future__ import annotations

from typing import Any

import torch
from tensordict.nn import TensorDictModule
from torch import nn
from torchrl.modules import MLP, ProbabilisticActor, TanhNormal

# The actor's layers are re-exported here for the trainer, which builds both networks from this module.
from mappo_training.actor import (
    CentroidFeature,
    FixedScale,
    NearestFirstTargets,
    actor_net,
    deterministic_action,
    env_info_of,
    feature_lattice,
    observation_scaling,
    zero_loc_outputs,
)

__all__ = [
    "ACTION_KEY",
    "LOG_PROB_KEY",
    "OBS_KEY",
    "VALUE_KEY",
    "CentroidFeature",
    "CriticNet",
    "FixedScale",
    "NearestFirstTargets",
    "actor_net",
    "deterministic_action",
    "env_info_of",
    "feature_lattice",
    "make_actor",
    "make_critic",
    "observation_scaling",
    "zero_loc_outputs",
]

OBS_KEY = ("agents", "observation")
ACTION_KEY = ("agents", "action")
LOG_PROB_KEY = ("agents", "action_log_prob")
VALUE_KEY = ("agents", "state_value")


class CriticNet(nn.Module):
    """``state (…, S)`` (+ own observations ``(…, N, obs_dim)``) ``→ V (…, N, 1)``, for any ``N``.

    ``state`` layout (``SwarmEnv.state``): positions ``2N``, velocities ``2N``, targets
    ``2M``, ``t / T``; ``N`` is read from its length, so the parameters do not depend on it.
    Every agent becomes a token ``[position, velocity, every target relative to it]``
    ``(…, N, 4 + 2M)`` (scaled), embedded by a shared layer ``(…, N, pool_cells)``; the team is
    summarised by the mean and the max of the embeddings over agents (permutation-invariant and
    of fixed size at every ``N``). The value MLP reads ``[mean, max, scaled targets, t/T]``, plus,
    with ``per_agent=True``, the agent's own embedding and scaled observation, one value per agent;
    without it one team value, broadcast to every agent.
    """

    def __init__(
        self, env_info: dict[str, Any], cells: int, depth: int, per_agent: bool = False, pool_cells: int = 64
    ) -> None:
        super().__init__()
        self.per_agent = per_agent
        m, size = env_info["n_targets"], env_info["arena_size"]
        self.n_targets = m
        self.centre = size / 2.0
        self.max_speed = float(env_info["max_speed"])
        self.rel_scale = size / 4.0
        self.embed = nn.Sequential(nn.Linear(4 + 2 * m, pool_cells), nn.Tanh())
        own = env_info["obs_dim"] + pool_cells if per_agent else 0
        self.scale_obs = FixedScale(*observation_scaling(env_info)) if per_agent else None
        self.mlp = MLP(
            in_features=2 * pool_cells + 2 * m + 1 + own,
            out_features=1,
            depth=depth,
            num_cells=cells,
            activation_class=nn.Tanh,
        )

    def n_agents_of(self, state: torch.Tensor) -> int:
        """``N`` from the state's length ``4N + 2M + 1``."""
        n, rest = divmod(state.shape[-1] - 2 * self.n_targets - 1, 4)
        if rest or n < 1:
            raise ValueError(
                f"state of size {state.shape[-1]} is invalid: expected 4N + 2M + 1 with M={self.n_targets}, N >= 1"
            )
        return n

    def forward(self, state: torch.Tensor, obs: torch.Tensor | None = None) -> torch.Tensor:
        n, m = self.n_agents_of(state), self.n_targets
        pos = state[..., : 2 * n].unflatten(-1, (n, 2))  # (…, N, 2)
        vel = state[..., 2 * n : 4 * n].unflatten(-1, (n, 2))
        tgt = state[..., 4 * n : 4 * n + 2 * m].unflatten(-1, (m, 2))  # (…, M, 2)
        rel = (tgt.unsqueeze(-3) - pos.unsqueeze(-2)).flatten(-2) / self.rel_scale  # (…, N, 2M)
        tokens = torch.cat([(pos - self.centre) / self.centre, vel / self.max_speed, rel], dim=-1)
        emb = self.embed(tokens)  # (…, N, pool_cells)
        team = torch.cat(
            [emb.mean(-2), emb.amax(-2), ((tgt - self.centre) / self.centre).flatten(-2), state[..., -1:]], dim=-1
        )
        if self.scale_obs is None:
            value = self.mlp(team)
            return value.unsqueeze(-2).expand(*value.shape[:-1], n, 1)
        if obs is None:
            raise ValueError("obs=None is invalid for a per-agent critic: expected observations (…, N, obs_dim)")
        team = team.unsqueeze(-2).expand(*team.shape[:-1], n, team.shape[-1])
        return self.mlp(torch.cat([team, emb, self.scale_obs(obs)], dim=-1))


def make_actor(net: nn.Module) -> ProbabilisticActor:
    """Wrap the actor net as a TorchRL probabilistic actor (log-prob under ``("agents", "action_log_prob")``)."""
    module = TensorDictModule(net, in_keys=[OBS_KEY], out_keys=[("agents", "loc"), ("agents", "scale")])
    return ProbabilisticActor(
        module=module,
        in_keys=[("agents", "loc"), ("agents", "scale")],
        out_keys=[ACTION_KEY],
        distribution_class=TanhNormal,
        distribution_kwargs={"low": 0.0, "high": 1.0},
        return_log_prob=True,
        log_prob_key=LOG_PROB_KEY,
    )


def make_critic(
    env_info: dict[str, Any], cells: int, depth: int, per_agent: bool = False, pool_cells: int = 64
) -> TensorDictModule:
    """The centralised critic as a module ``"state" (+ own observation) → ("agents", "state_value")``."""
    in_keys: list[Any] = ["state", OBS_KEY] if per_agent else ["state"]
    net = CriticNet(env_info, cells, depth, per_agent, pool_cells)
    return TensorDictModule(net, in_keys=in_keys, out_keys=[VALUE_KEY])
