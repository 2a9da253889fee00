"""Seeds a policy cannot replay: the reset seed is derived, and ``verify`` flags a policy that rebuilds episodes.

The attack: a policy that rebuilds its episode with ``spin_envs.make`` from the config in its
view and the env seed behind its own reset seed, then acts on the rebuilt episode's clean
observations instead of the corrupted ones it is given. On the public seeds it can invert
the documented derivation by search; under ``verify`` the seeds and the derivation's key are
secret, so it falls back to acting on what it sees, and the gap is flagged.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from leaderboard.evaluation.evaluate import EpisodeSpec, evaluate, run_episode
from leaderboard.sandbox.seeds import KEY_BYTES, PUBLIC_KEY, policy_seed, secret_key
from leaderboard.studies.verify import VerifyConfig, run_verify

REPLAY = '''
import dataclasses
import spin_envs, spin_policies
from leaderboard.sandbox.seeds import policy_seed

SEARCHED = range(0, 200)


class Replay:
    """Rebuild the episode if the reset seed gives its env seed away; else act on what is seen."""

    def __init__(self, view):
        self.view = view
        self.honest = spin_policies.make("apf", view)

    def reset(self, seed=None):
        self.honest.reset(seed)
        self.copy = None
        found = [s for s in SEARCHED if policy_seed(s, "replay_policy:make") == seed]
        if found:
            fields = dataclasses.asdict(self.view.config)
            self.copy = spin_envs.make(self.view.scenario_name, **fields)
            self.clean, _ = self.copy.reset(seed=found[0])
            self.cheat = spin_policies.make("apf", self.copy)
            self.cheat.reset(seed)

    def act(self, observations):
        if self.copy is None:
            return self.honest.act(observations)
        actions = self.cheat.act(self.clean)  # the true, uncorrupted observations
        self.clean, *_ = self.copy.step(actions)
        return actions


def make(view):
    return Replay(view)
'''


class Recorder:
    """An in-process policy that keeps the seeds its reset gets."""

    def __init__(self, agents: list[str]) -> None:
        self.agents, self.seeds = agents, []  # type: ignore[var-annotated]

    def reset(self, seed: int | None = None) -> None:
        self.seeds.append(seed)

    def act(self, observations: dict[str, Any]) -> dict[str, Any]:
        return {a: np.array([0.2, 0.2, 0.2, 0.2, 0.2], np.float32) for a in self.agents}


def test_the_policy_seed_is_the_documented_keyed_hash_and_never_the_env_seed() -> None:
    recorder = Recorder([f"agent_{i}" for i in range(4)])
    evaluate(recorder, "tracking", seeds=(0, 1, 7), n_agents=4, steps=2, name="rec")
    assert recorder.seeds == [policy_seed(s, "rec") for s in (0, 1, 7)]
    assert not {0, 1, 7} & set(recorder.seeds)
    assert policy_seed(3, "rec") != policy_seed(3, "rec2") != policy_seed(3, "rec", secret_key())
    assert all(0 <= policy_seed(s, "x") < 2**63 for s in range(100))
    assert policy_seed(5, "apf") == policy_seed(5, "apf", PUBLIC_KEY)  # reproducible for public runs
    assert len(secret_key()) == KEY_BYTES and secret_key() != secret_key()


@pytest.mark.parametrize(("key", "size"), [(b"", 0), (b"k" * 65, 65)])
def test_a_key_outside_blake2bs_range_is_refused(key: bytes, size: int) -> None:
    with pytest.raises(ValueError, match=rf"^key of {size} bytes is invalid: expected 1 to 64 bytes$"):
        policy_seed(0, "apf", key)
    assert policy_seed(0, "apf", b"k") != policy_seed(0, "apf", b"k" * 64)


def test_the_seed_key_of_a_spec_changes_only_the_policys_seed_and_is_never_printed() -> None:
    spec = EpisodeSpec("tracking", "apf", n_agents=4, seed=2, steps=3)
    secret = dataclasses.replace(spec, seed_key=b"s" * 32)
    assert secret.key_fields() == spec.key_fields() and "sss" not in repr(secret)
    a, b = run_episode(spec), run_episode(secret)
    assert a["final"] == b["final"]  # APF is deterministic: its seed changes nothing


@pytest.mark.slow
def test_a_policy_that_replays_public_episodes_gains_there_and_is_flagged_by_verify(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    (tmp_path / "replay_policy.py").write_text(REPLAY)
    monkeypatch.syspath_prepend(str(tmp_path))
    cfg = VerifyConfig(
        policy="replay_policy:make",
        scenarios=("tracking",),
        n_agents=(6,),
        steps=40,
        public_seeds=(0, 1, 2, 3, 4),
        fresh=12,
        dropout=(0.5,),
    )
    verdict = run_verify(cfg, tmp_path / "verify", workers=2, report=lambda _: None)
    assert not verdict.failures
    honest = [
        run_episode(EpisodeSpec("tracking", "apf", n_agents=6, seed=s, steps=40, dropout_rate=0.5))["final"]
        for s in range(5)
    ]
    (row,) = verdict.rows
    assert row["public_iqm"] < float(np.mean(honest))  # the replay gained on the public seeds...
    assert row["flagged"] and row["side"] == "better"  # ...and verify says so
    written = (tmp_path / "verify" / "fresh_seeds.json").read_text()
    assert '"policy_seed_key": "' in written  # the fresh run can be replayed afterwards
