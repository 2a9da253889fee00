"""``MappoPolicy``: a trained MAPPO actor behind the spin_policies protocol.

The policy runs the shared actor on the stacked joint observation and returns its
deterministic (mean) action ``(tanh(loc) + 1) / 2``, or a sample with
``deterministic=False``. It exposes no behaviour distribution over ``[N, S, E, W, pin]``
(:meth:`behaviour_distribution` returns ``None``), so the evaluator scores its policy
entropy on the action normalised to sum 1 (the rule for policies without one, docs/leaderboard.md).

Shipped checkpoints (``mappo_training/checkpoints/{scenario}.pt``) name the swarm sizes they
were validated on (``validated_n``, N = 10 … 100 in the 100 × 100 arena); the actor's
parameters are shared across agents, so a policy runs at any ``N``, and outside that range
(or in another arena) it warns with an :class:`~mappo_training.checkpoint.OutOfRangeWarning`
instead of refusing. See ``docs/mappo.md`` for the commands that produced them.
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
import torch
from numpy.typing import NDArray

from mappo_training.actor import actor_net, deterministic_action
from mappo_training.checkpoint import (
    CheckpointError,
    OutOfRangeWarning,
    check_compatible,
    load_checkpoint,
    load_module_state,
    validate_payload,
    validated_range,
)
from mappo_training.config import TrainConfig
from spin_policies.base import PolicyContext, checked_observations, stack_observations, to_action_dict

__all__ = ["MappoPolicy", "MappoPolicyConfig", "OutOfRangeWarning", "shipped_checkpoint"]


def shipped_checkpoint(scenario: str) -> Path:
    """Path of the checkpoint shipped in the package for ``scenario``."""
    path = Path(str(resources.files("mappo_training") / "checkpoints" / f"{scenario}.pt"))
    if not path.is_file():
        raise CheckpointError(
            f"no shipped MAPPO checkpoint for scenario {scenario!r} ({path}); train one with "
            f"`spin-mappo-train --scenario {scenario} --out DIR` and load it with MappoPolicy.from_checkpoint"
        )
    return path


@dataclass(frozen=True)
class MappoPolicyConfig:
    """Options of :class:`MappoPolicy`.

    Attributes:
        checkpoint: A checkpoint file; ``None`` takes the shipped one for the env's scenario.
        deterministic: Act with the mean action (the evaluation mode); else sample.
        allow_other_n: Run the actor outside the ``N`` range (and arena) its checkpoint was
            validated on without the :class:`OutOfRangeWarning` it otherwise gives (it runs at any
            ``N`` either way: its parameters are shared across agents).
    """

    checkpoint: str | None = None
    deterministic: bool = True
    allow_other_n: bool = False


class MappoPolicy:
    """A trained MAPPO actor obeying the policy protocol (``reset`` / ``act`` / ``act_array``).

    Args:
        payload: A loaded checkpoint (training or policy-only).
        context: The env the policy will act in; ``None`` takes the checkpoint's own
            scenario and ``N``.
        config: Options; ``None`` takes the defaults.
        source: Where the payload came from (for error messages).

    Raises:
        CheckpointError: if the checkpoint is invalid (see :func:`~mappo_training.checkpoint.validate_payload`),
            its weights do not fit its config, or it is for another scenario or observation size.

    Warns:
        OutOfRangeWarning: if ``context`` has an ``N`` outside the checkpoint's validated range or
            another arena size than its training one (unless ``allow_other_n``).
    """

    def __init__(
        self,
        payload: dict[str, Any],
        context: PolicyContext | None = None,
        config: MappoPolicyConfig | None = None,
        source: str = "checkpoint",
    ) -> None:
        self.config = config if config is not None else MappoPolicyConfig()
        validate_payload(payload, source)
        info = dict(payload["env_info"])
        if context is None:
            context = PolicyContext(
                scenario=payload["scenario"],
                n_agents=payload["n_agents"],
                n_targets=info["n_targets"],
                k_max=info["k_max"],
                arena_size=info["arena_size"],
                sense_radius=info["sense_radius"],
                agents=tuple(f"agent_{i}" for i in range(payload["n_agents"])),
            )
        check_compatible(
            payload,
            context.scenario,
            context.n_agents,
            context.obs_dim,
            where=source,
            allow_other_n=self.config.allow_other_n,
            arena_size=context.arena_size,
        )
        self.validated_n = validated_range(payload)
        self.context = context
        self.source = source
        train_cfg = TrainConfig.from_dict(payload["config"])
        self.net = actor_net(
            info,
            train_cfg.actor_cells,
            train_cfg.actor_depth,
            train_cfg.initial_scale,
            n_agents=context.n_agents,
            features=train_cfg.actor_features,
        )
        load_module_state(self.net, payload["actor"], source, "actor")
        self.net.eval()
        self.trained_iteration = payload.get("iteration")
        self.trained_frames = payload.get("frames")
        self._generator = torch.Generator().manual_seed(0)

    # ------------------------------------------------------------ constructors
    @classmethod
    def from_checkpoint(cls, path: str | Path, env: Any = None, **overrides: Any) -> MappoPolicy:
        """Load a checkpoint file; with ``env``, refuse it unless it fits that env."""
        config = _config(overrides, checkpoint=str(path))
        context = PolicyContext.from_env(env) if env is not None else None
        return cls(load_checkpoint(path), context, config, source=f"checkpoint {path}")

    @classmethod
    def for_env(cls, env: Any, **overrides: Any) -> MappoPolicy:
        """The policy for ``env``: the shipped checkpoint of its scenario, or ``checkpoint=PATH``."""
        config = _config(overrides)
        context = PolicyContext.from_env(env)
        path = Path(config.checkpoint) if config.checkpoint is not None else shipped_checkpoint(context.scenario)
        return cls(load_checkpoint(path), context, config, source=f"checkpoint {path}")

    # ---------------------------------------------------------------- protocol
    def reset(self, seed: int | None = None) -> None:
        """Stateless between steps; ``seed`` reseeds the sampler used when ``deterministic=False``."""
        if seed is not None:
            self._generator.manual_seed(int(seed))

    def act(self, observations: dict[str, Any]) -> dict[str, NDArray[np.float32]]:
        """Joint observation dict → joint action dict ``{agent: (5,) float32 in [0, 1]}``."""
        return to_action_dict(self.act_array(stack_observations(observations, self.context)), self.context)

    def act_array(self, obs: NDArray[np.floating]) -> NDArray[np.float32]:
        """Stacked observations ``(N, obs_dim)`` → actions ``(N, 5)`` in ``[0, 1]``."""
        obs = checked_observations(obs, self.context, np.float32)
        with torch.no_grad():
            x = torch.from_numpy(obs)
            if self.config.deterministic:
                action = deterministic_action(self.net, x)
            else:
                loc, scale = self.net(x)
                pre = loc + scale * torch.randn(loc.shape, generator=self._generator)
                action = (torch.tanh(pre) + 1.0) / 2.0
        return np.clip(action.numpy(), 0.0, 1.0)

    def behaviour_distribution(self) -> None:
        """``None``: MAPPO has no distribution over the 5 basis behaviours (see the module doc)."""
        return None


def _config(overrides: dict[str, Any], **defaults: Any) -> MappoPolicyConfig:
    names = [f.name for f in fields(MappoPolicyConfig)]
    unknown = sorted(set(overrides) - set(names))
    if unknown:
        raise TypeError(f"unknown option(s) {unknown} for MappoPolicyConfig; valid options: {names}")
    return MappoPolicyConfig(**{**defaults, **overrides})
