"""The leaderboard's public Python API: the evaluator's names, on the package and on ``leaderboard.evaluate``."""

from __future__ import annotations

import subprocess
import sys

import leaderboard
from leaderboard.evaluation import evaluate as evaluator


def test_the_evaluator_is_reachable_by_every_documented_path() -> None:
    from leaderboard.evaluate import EpisodeSpec, evaluate, score

    assert evaluate is evaluator.evaluate and score is evaluator.score and EpisodeSpec is evaluator.EpisodeSpec
    assert leaderboard.score is evaluator.score and leaderboard.run_episode is evaluator.run_episode
    assert leaderboard.evaluate.evaluate is evaluator.evaluate
    for name in leaderboard.__all__:
        assert getattr(leaderboard, name) is not None, name


def test_leaderboard_evaluate_is_callable_as_the_function() -> None:
    kwargs = {"seeds": [0], "n_agents": 4, "steps": 3}

    def untimed(records: list[dict]) -> list[dict]:  # wall-clock timings are the only fields that differ
        return [{k: v for k, v in r.items() if k != "timing"} for r in records]

    assert untimed(leaderboard.evaluate("apf", "tracking", **kwargs)) == untimed(
        evaluator.evaluate("apf", "tracking", **kwargs)
    )


def test_importing_the_package_imports_nothing_else() -> None:
    code = "import sys, leaderboard; print('numpy' in sys.modules, 'leaderboard.evaluation' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.split() == ["False", "False"]
