"""``make_vec`` estimates its memory before allocating and refuses above one env's limit, naming the estimate."""

from __future__ import annotations

import re

import pytest

import spin_envs
import spin_envs.config as world_config
from spin_envs.vector import make_vec


def test_a_million_copies_are_refused_before_any_allocation() -> None:
    each = spin_envs.make("tracking").unwrapped.config.estimated_bytes()
    most = world_config.MAX_ENV_BYTES // each
    message = (
        f"num_envs=1000000 is invalid: expected at most {most:,} copies of this config; they would need about "
        f"{10**6 * each / 2**30:.1f} GiB (limit MAX_ENV_BYTES = 8 GiB)"
    )
    with pytest.raises(ValueError, match=f"^{re.escape(message)}$"):
        make_vec("tracking", num_envs=10**6)


def test_the_limit_is_the_single_envs_and_its_boundary_is_inclusive(monkeypatch: pytest.MonkeyPatch) -> None:
    each = spin_envs.make("tracking").unwrapped.config.estimated_bytes()
    monkeypatch.setattr(world_config, "MAX_ENV_BYTES", 3 * each)
    assert make_vec("tracking", num_envs=3).num_envs == 3  # exactly on the limit
    with pytest.raises(ValueError, match=r"^num_envs=4 is invalid: expected at most 3 copies of this config"):
        make_vec("tracking", num_envs=4)
    with pytest.raises(ValueError, match=r"^n_agents=10 is invalid"):  # one env over the same limit
        monkeypatch.setattr(world_config, "MAX_ENV_BYTES", each - 1)
        spin_envs.make("tracking")
