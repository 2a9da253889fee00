"""Shared fixtures: one torch thread, tiny configs, and one short trained run reused by several tests."""

from __future__ import annotations

import pytest
import torch

from mappo_training.config import TrainConfig

torch.set_num_threads(1)


def tiny_config(scenario: str = "tracking", iterations: int = 2, **changes) -> TrainConfig:
    """A config whose iterations take well under a second each."""
    base = dict(
        scenario=scenario,
        n_envs=2,
        max_cycles=120,
        ppo_epochs=1,
        minibatch_frames=120,
        actor_cells=32,
        critic_cells=32,
        checkpoint_every=1,
        eval_every=iterations,
        eval_seeds=(100,),
    )
    base.update(changes)
    cfg = TrainConfig(**base)
    return cfg.replace(total_frames=iterations * cfg.frames_per_batch)


@pytest.fixture(scope="session")
def trained_run(tmp_path_factory):
    """A finished two-iteration tracking run: ``(out_dir, summary)``."""
    from mappo_training.trainer import train

    out = tmp_path_factory.mktemp("tracking_run")
    summary = train(tiny_config("tracking"), out, progress=False)
    return out, summary
