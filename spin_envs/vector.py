"""``SwarmVectorEnv``: ``E`` copies of a scenario as one Gymnasium vector env, stepped in one array step.

Each sub-env is the centralised view of one copy: observation ``(N, obs_dim)`` float32,
action ``(N, 5)`` in ``[0, 1]``, the team reward, ``terminated`` when every agent of the
copy has failed (attrition; never otherwise) and ``truncated`` after ``max_cycles`` steps.
The batch: observations ``(E, N, obs_dim)``, actions ``(E, N, 5)``, rewards, terminations
and truncations ``(E,)``. Under attrition the shapes stay fixed: a failed agent's row is all
zeros and ``infos["alive"]`` ``(E, N)`` bool (mask ``infos["_alive"]``, every copy) says which
agents are live; the reward and :meth:`SwarmVectorEnv.task_metric` are over the survivors.

Seeding follows Gymnasium's convention for sub-envs: ``reset(seed=s)`` resets copy ``e``
with seed ``s + e`` (a list gives one seed per copy), so copy ``e`` plays exactly the
episode of ``spin_envs.make(id).reset(seed=s + e)``, stress included.

Autoreset: ``autoreset_mode="next_step"`` (Gymnasium's default): a copy truncated or
terminated by a step is reset by the next ``step`` call, which ignores that copy's action
and returns its first observation with reward 0 and both flags False. ``"same_step"``: the
copy is reset within the same step; its last observation is in ``infos["final_obs"]`` (an
object array, ``None`` for the other copies, mask ``infos["_final_obs"]``).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv
from numpy.typing import NDArray

import spin_envs.config as world_config
from spin_envs.config import WorldConfig
from spin_envs.env import build_config, split_faults
from spin_envs.registry import REGISTRY, resolve_id
from spin_envs.scenarios.base import FloatArray
from spin_envs.validation import known_reset_options
from spin_envs.world import BatchedWorld
from spin_envs.wrappers import stress_layers

_MODES = {"next_step": AutoresetMode.NEXT_STEP, "same_step": AutoresetMode.SAME_STEP}


def check_batch_memory(config: WorldConfig, num_envs: Any) -> None:
    """Refuse ``num_envs`` copies of ``config`` whose estimated memory exceeds ``MAX_ENV_BYTES``.

    The same limit as one env's config check (:meth:`~spin_envs.config.WorldConfig.estimated_bytes`
    per copy), applied before anything is allocated. A ``num_envs`` that is no integer >= 1 is
    left to :class:`~spin_envs.world.BatchedWorld`'s own message.

    Raises:
        ValueError: naming ``num_envs``, the estimate and the limit.
    """
    if isinstance(num_envs, bool) or not isinstance(num_envs, (int, np.integer)) or num_envs < 1:
        return
    limit, each = world_config.MAX_ENV_BYTES, config.estimated_bytes()
    need = int(num_envs) * each
    if need > limit:
        raise ValueError(
            f"num_envs={int(num_envs)!r} is invalid: expected at most {limit // max(each, 1):,} copies of this "
            f"config; they would need about {need / 2**30:.1f} GiB (limit MAX_ENV_BYTES = {limit / 2**30:.0f} GiB)"
        )


class SwarmVectorEnv(VectorEnv):
    """``num_envs`` copies of a registered scenario in one :class:`~spin_envs.world.BatchedWorld`.

    Args:
        env_id: A registered id or a short scenario name.
        num_envs: Number of copies ``E``.
        noise_sigma: Gaussian observation noise (per copy, its own seeded stream).
        dropout_rate: Coordinate dropout (per copy, its own seeded stream).
        autoreset_mode: ``"next_step"`` (default) or ``"same_step"`` (see the module doc).
        threads: Threads of the world's compiled kernels (``None``: auto, see
            :class:`~spin_envs.world.BatchedWorld`); any number gives the same results.
        **overrides: Config fields of the scenario and fault levels (``attrition_rate=`` …,
            fields of :class:`~spin_envs.config.FaultConfig`; each copy draws its own faults).
    """

    def __init__(
        self,
        env_id: str,
        num_envs: int = 1,
        *,
        noise_sigma: float = 0.0,
        dropout_rate: float = 0.0,
        autoreset_mode: str | AutoresetMode = "next_step",
        threads: int | None = None,
        **overrides: Any,
    ) -> None:
        entry = REGISTRY[resolve_id(env_id)]
        scenario = entry.env_cls.scenario
        faults, overrides = split_faults(None, overrides)
        self.config = build_config(scenario.config_cls, None, {**entry.defaults, **overrides})
        check_batch_memory(self.config, num_envs)
        mode = autoreset_mode.value if isinstance(autoreset_mode, AutoresetMode) else autoreset_mode
        if mode not in _MODES:
            raise ValueError(f"autoreset_mode={autoreset_mode!r} is invalid: expected one of {list(_MODES)}")
        self.autoreset_mode = _MODES[mode]
        self.world = BatchedWorld(
            scenario, self.config, num_envs, stress_layers(noise_sigma, dropout_rate), threads, faults=faults
        )
        self.scenario = scenario
        self.num_envs = self.world.num_envs
        n, d = self.config.n_agents, self.world.obs_dim
        self.single_observation_space = spaces.Box(
            np.broadcast_to(self.world.obs_low, (n, d)).copy(),
            np.broadcast_to(self.world.obs_high, (n, d)).copy(),
            dtype=np.float32,
        )
        self.single_action_space = spaces.Box(0.0, 1.0, (n, 5), np.float32)
        self.observation_space = spaces.Box(
            np.broadcast_to(self.world.obs_low, (self.num_envs, n, d)).copy(),
            np.broadcast_to(self.world.obs_high, (self.num_envs, n, d)).copy(),
            dtype=np.float32,
        )
        self.action_space = spaces.Box(0.0, 1.0, (self.num_envs, n, 5), np.float32)
        self.metadata = {"autoreset_mode": self.autoreset_mode, "render_modes": []}
        self.render_mode = None
        self.spec = None
        self._autoreset = np.zeros(self.num_envs, bool)
        self._attrition = self.world.faults.attrition_rate > 0
        self._every_copy = np.ones(self.num_envs, bool)  # the mask of infos["alive"]: read, never written

    def reset(
        self, *, seed: int | list[int | None] | None = None, options: dict[str, Any] | None = None
    ) -> tuple[NDArray[np.float32], dict[str, Any]]:
        """Reset every copy (or those in ``options["reset_mask"]``).

        Args:
            seed: ``s`` resets copy ``e`` with ``s + e``; a list gives one seed per copy.
            options: ``"reset_mask"`` ``(E,)`` bool selects the copies to reset; the keys of
                :func:`spin_envs.validation.check_reset_options` with a leading ``E`` axis
                give each copy's start (rows of copies not reset are ignored).

        Returns:
            ``(observations (E, N, obs_dim), infos)``; ``infos`` holds ``"alive"`` under attrition.
        """
        options = dict(options or {})
        mask = np.asarray(options.pop("reset_mask", np.ones(self.num_envs, bool)))
        if mask.shape != (self.num_envs,) or mask.dtype != np.bool_:
            raise ValueError(f"options['reset_mask'] must be a bool array of shape ({self.num_envs},), got {mask!r}")
        copies = np.flatnonzero(mask)
        if seed is None:
            seeds: list[int | None] = [None] * self.num_envs
        elif isinstance(seed, bool):  # an int subclass, but never meant as a seed
            raise TypeError(f"seed={seed!r} is invalid: expected an int, one seed per copy, or None")
        elif isinstance(seed, (int, np.integer)):
            seeds = [int(seed) + e for e in range(self.num_envs)]
        else:
            seeds = list(seed)
            if len(seeds) != self.num_envs:
                raise ValueError(f"seed has {len(seeds)} entries: expected one per copy ({self.num_envs})")
        stacked = {k: np.asarray(v) for k, v in known_reset_options(options).items()}
        for key, value in stacked.items():
            if value.ndim == 0 or value.shape[0] != self.num_envs:
                raise ValueError(
                    f"options[{key!r}] has shape {value.shape}: expected a leading axis of {self.num_envs} copies"
                )
        per_copy = [{k: v[e] for k, v in stacked.items()} for e in copies.tolist()]
        self.world.reset(copies, [seeds[e] for e in copies.tolist()], per_copy)
        self._autoreset[copies] = False
        infos = {"alive": self.world.alive, "_alive": self._every_copy} if self._attrition else {}
        return self.world.obs.copy(), infos

    def step(
        self, actions: NDArray[Any]
    ) -> tuple[NDArray[np.float32], FloatArray, NDArray[np.bool_], NDArray[np.bool_], dict[str, Any]]:
        """Step every copy with actions ``(E, N, 5)``; see the module doc for autoreset."""
        pending = self._autoreset if self._autoreset.any() else None
        obs, reward, truncated = self.world.step(actions, reset=pending)
        truncated = truncated.copy()
        terminated = self.world.terminated.copy()
        infos: dict[str, Any] = {}
        out = obs  # a fresh array from the world at every step
        ended = truncated | terminated
        if self.autoreset_mode == AutoresetMode.NEXT_STEP:
            self._autoreset = ended
        else:
            done = np.flatnonzero(ended)
            if len(done):
                final = np.full(self.num_envs, None, dtype=object)
                for e in done.tolist():
                    final[e] = out[e].copy()
                infos = {"final_obs": final, "_final_obs": ended}
                out = self.world.reset(done)
        if self._attrition:  # of the observations returned (reset copies: every agent live)
            infos = {**infos, "alive": self.world.alive, "_alive": self._every_copy}
        return out, reward, terminated, truncated, infos

    # --------------------------------------------------------------- ground truth
    def task_metric(self) -> FloatArray:
        """``(E,)`` primary task metric of each copy's true state, over its surviving agents."""
        return self.world.task_metric()

    @property
    def alive(self) -> NDArray[np.bool_]:
        """``(E, N)`` True for the agents that have not failed."""
        return self.world.alive

    def failed_fraction(self) -> FloatArray:
        """``(E,)`` fraction of each copy's agents that have failed so far."""
        return self.world.failed_fraction()

    def state(self) -> NDArray[np.float32]:
        """``(E, 4N + 2M + 1)`` global states."""
        return self.world.state()

    def close(self, **kwargs: Any) -> None:
        """Nothing to release: the copies live in this process's arrays."""


def make_vec(env_id: str, num_envs: int = 1, **kwargs: Any) -> SwarmVectorEnv:
    """Create the batched Gymnasium vector env of ``num_envs`` copies (Gymnasium's ``vector_entry_point``).

    Args:
        env_id: A registered id or a short scenario name.
        num_envs: Number of copies ``E``.
        **kwargs: ``noise_sigma``, ``dropout_rate``, ``autoreset_mode``, ``threads`` and config fields.
    """
    return SwarmVectorEnv(env_id, num_envs=num_envs, **kwargs)
