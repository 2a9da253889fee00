"""Train Stable-Baselines3 PPO on a spin_envs scenario (Tracking) with parameter sharing, then evaluate it.

A worked example of plugging a third-party single-agent learner into the envs (see
``docs/sb3_example.md``). SuperSuit turns the PettingZoo parallel env into a vector
env with one slot per agent (``pettingzoo_env_to_vec_env_v1``), so one PPO policy
is shared by all ``N`` agents, and stacks a few copies of it for SB3
(``concat_vec_envs_v1(..., base_class="stable_baselines3")``). ``VecNormalize``
standardises the raw arena-unit observations and the shaped team reward.

Evaluation runs the trained policy deterministically (the mean action) on fresh
seeds, never the training seeds, and reports the scenario's primary metric at the end
(``env.task_metric()``: in Tracking the mean agent–target distance) next to a uniform
random policy and a "stand still" policy on the same seeds. ``--env`` picks the scenario
(default: the first registered, ``spin/Tracking-v0``, the one of ``docs/sb3_example.md``).

Needs ``pip install stable-baselines3 --no-deps`` (torch, gymnasium and cloudpickle
are already there); SB3 is not a test requirement. Usage::

    OMP_NUM_THREADS=1 python benchmarks/sb3_ppo.py --timesteps 1200000
    OMP_NUM_THREADS=1 python benchmarks/sb3_ppo.py --eval-only runs/sb3_ppo_tracking
"""

from __future__ import annotations

import argparse
import json
import time
import warnings
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

import spin_envs

#: The default scenario: the first registered one (Tracking).
ENV_ID = spin_envs.resolve_id(spin_envs.scenario_names()[0])


def make_vec_env(env_id: str, n_agents: int, num_vec_envs: int) -> Any:
    """SB3 vector env over ``num_vec_envs`` copies × ``n_agents`` agent slots."""
    import supersuit as ss
    from stable_baselines3.common.vec_env import VecEnvWrapper

    class SeededVecEnv(VecEnvWrapper):
        """Routes SB3's ``seed()`` to the next reset (SuperSuit 3.11's SB3 wrapper cannot seed)."""

        def __init__(self, venv: Any) -> None:
            super().__init__(venv)
            self._seed: int | None = None

        def seed(self, seed: int | None = None) -> list[int | None]:
            self._seed = seed
            return [None if seed is None else seed + i for i in range(self.num_envs)]

        def reset(self) -> np.ndarray:
            sb3_view = self.venv
            obs, sb3_view.reset_infos = sb3_view.venv.reset(seed=self._seed)
            self._seed = None
            return obs

        def step_wait(self) -> Any:
            return self.venv.step_wait()

    env = spin_envs.make(env_id, n_agents=n_agents)
    vec = ss.pettingzoo_env_to_vec_env_v1(env)
    vec = ss.concat_vec_envs_v1(vec, num_vec_envs=num_vec_envs, num_cpus=0, base_class="stable_baselines3")
    return SeededVecEnv(vec)


def evaluate(
    act: Callable[[np.ndarray, np.random.Generator], np.ndarray], env_id: str, n_agents: int, seeds: list[int]
) -> list[float]:
    """Final task metric (Tracking: mean agent–target distance) of a joint policy
    ``act(obs (N, d), rng) -> (N, 5)``, one per seed."""
    finals = []
    for seed in seeds:
        env = spin_envs.make(env_id, n_agents=n_agents).unwrapped
        obs = env.reset_arrays(seed=seed)
        rng = np.random.default_rng(seed)
        truncated = False
        while not truncated:
            obs, _, truncated = env.step_arrays(act(obs, rng))
        finals.append(env.task_metric())
    return finals


def summary(name: str, finals: list[float], initial: list[float]) -> dict[str, Any]:
    row = {
        "policy": name,
        "final_mean_distance": float(np.mean(finals)),
        "final_std": float(np.std(finals)),
        "per_seed": [round(f, 3) for f in finals],
        "initial_mean_distance": float(np.mean(initial)),
    }
    print(
        f"{name:<14} final mean distance {row['final_mean_distance']:7.3f} ± {row['final_std']:.3f}  "
        f"(initial {row['initial_mean_distance']:.3f}; per seed {row['per_seed']})"
    )
    return row


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument(
        "--timesteps", type=int, default=1_200_000, help="agent-steps of experience (all slots together)"
    )
    parser.add_argument("--env", default=ENV_ID, help="registered scenario id or name (default: %(default)s)")
    parser.add_argument("--n-agents", type=int, default=10)
    parser.add_argument("--num-vec-envs", type=int, default=4, help="env copies; slots = copies × agents")
    parser.add_argument("--n-steps", type=int, default=240, help="PPO rollout length per slot")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--eval-seeds", type=int, nargs="+", default=[100, 101, 102, 103, 104])
    parser.add_argument("--out", type=Path, default=Path("runs/sb3_ppo_tracking"))
    parser.add_argument(
        "--eval-only", type=Path, default=None, help="skip training; load model and stats from this folder"
    )
    args = parser.parse_args(argv)
    env_id = spin_envs.resolve_id(args.env)

    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import VecMonitor, VecNormalize

    torch.set_num_threads(1)
    warnings.filterwarnings("ignore", message="The `render_mode` attribute is not defined")
    folder = args.eval_only or args.out
    if args.eval_only is None:
        vec = VecMonitor(make_vec_env(env_id, args.n_agents, args.num_vec_envs))
        vec = VecNormalize(vec, norm_obs=True, norm_reward=True, gamma=0.95)
        model = PPO(
            "MlpPolicy",
            vec,
            n_steps=args.n_steps,
            batch_size=1200,
            n_epochs=5,
            learning_rate=3e-4,
            gamma=0.95,
            gae_lambda=0.95,
            ent_coef=0.0,
            policy_kwargs={"net_arch": [64, 64]},
            seed=args.seed,
            device="cpu",
            verbose=0,
        )
        start = time.perf_counter()
        model.learn(total_timesteps=args.timesteps, progress_bar=False)
        train_s = time.perf_counter() - start
        folder.mkdir(parents=True, exist_ok=True)
        model.save(folder / "model.zip")
        vec.save(str(folder / "vecnormalize.pkl"))
        print(
            f"trained {model.num_timesteps:,} agent-steps in {train_s:.0f} s ({model.num_timesteps / train_s:,.0f}/s)"
        )
        stats = vec
    else:
        train_s = None
        model = PPO.load(folder / "model.zip", device="cpu")
        stats = VecNormalize.load(str(folder / "vecnormalize.pkl"), make_vec_env(env_id, args.n_agents, 1))
    stats.training = False

    def ppo(obs: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        action, _ = model.predict(stats.normalize_obs(obs), deterministic=True)
        return np.clip(action, 0.0, 1.0)

    def random_policy(obs: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        return rng.random((len(obs), 5))

    def still(obs: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        return np.zeros((len(obs), 5))

    seeds = args.eval_seeds
    initial = []
    for seed in seeds:
        env = spin_envs.make(env_id, n_agents=args.n_agents).unwrapped
        env.reset_arrays(seed=seed)
        initial.append(env.task_metric())
    print(f"evaluation on seeds {seeds}, N = {args.n_agents}, deterministic PPO actions:")
    rows = [
        summary("PPO (shared)", evaluate(ppo, env_id, args.n_agents, seeds), initial),
        summary("random", evaluate(random_policy, env_id, args.n_agents, seeds), initial),
        summary("stand still", evaluate(still, env_id, args.n_agents, seeds), initial),
    ]
    result = {"timesteps": int(model.num_timesteps), "train_seconds": train_s, "eval_seeds": seeds, "rows": rows}
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "eval.json").write_text(json.dumps(result, indent=2))


if __name__ == "__main__":
    main()
