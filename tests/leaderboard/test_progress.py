"""The sweep's progress bar shows a remaining time only from episodes after the compiling ones; the compile notice."""

from __future__ import annotations

import io
from types import SimpleNamespace

import pytest

import spin_envs
from leaderboard.execution import progress
from leaderboard.execution.progress import COMPILE_NOTICE, EpisodeBar, compile_notice
from spin_envs.kernels.cache import STEP_KERNELS, cached


class Clock:
    def __init__(self) -> None:
        self.now = 0.0

    def __call__(self) -> float:
        return self.now


def test_no_remaining_time_until_an_episode_after_each_workers_first_has_finished() -> None:
    clock = Clock()
    bar = EpisodeBar(10, "run", enabled=True, warm_up=2, file=io.StringIO(), clock=clock)
    bar.skip(2)  # reused records
    for t in (60.0, 61.0):  # each worker's first episode, slow: it compiled
        clock.now = t
        bar.episode_done()
        assert "left" not in str(bar.bar)
    clock.now = 63.0  # two more episodes in the 2 s since the warm-up: 1 ep/s, 4 left
    bar.episode_done()
    bar.episode_done()
    line = str(bar.bar)
    assert "| 6/10 [" in line and line.endswith(", 00:04 left, 1.00 ep/s]"), line
    bar.close()


def test_a_disabled_bar_counts_and_draws_nothing() -> None:
    out = io.StringIO()
    bar = EpisodeBar(3, "run", enabled=False, warm_up=1, file=out)
    for _ in range(3):
        bar.episode_done()
    bar.above(out.write, "said")
    bar.close()
    assert out.getvalue() == "said" and bar.finished == 3


def test_warm_up_must_be_at_least_one() -> None:
    with pytest.raises(ValueError, match=r"warm_up=0 is invalid: expected an integer >= 1"):
        EpisodeBar(3, "run", enabled=False, warm_up=0)


@pytest.mark.parametrize(("state", "said"), [(False, COMPILE_NOTICE), (True, None), (None, None)])
def test_the_notice_is_given_only_when_the_kernels_would_compile(
    state: bool | None, said: str | None, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(progress, "step_kernels_cached", lambda: state)
    assert compile_notice() == said


def _dispatcher(index: object) -> SimpleNamespace:
    return SimpleNamespace(_cache=SimpleNamespace(_cache_file=SimpleNamespace(_load_index=lambda: index)))


def test_cached_reads_numbas_index_and_admits_when_it_cannot() -> None:
    assert cached([_dispatcher({"sig": "entry"}), _dispatcher({"sig": "entry"})]) is True
    assert cached([_dispatcher({"sig": "entry"}), _dispatcher({})]) is False  # missing, stale or another numba
    assert cached([object()]) is None  # not a numba dispatcher with a cache
    env = spin_envs.make("tracking", n_agents=3)
    env.reset(seed=0)
    env.step({a: [1.0, 0.0, 0.0, 0.0, 0.0] for a in env.agents})  # compiled (and cached) by now
    assert cached(STEP_KERNELS) is True
