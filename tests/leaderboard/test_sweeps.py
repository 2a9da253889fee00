"""Study plans: the paper's grids, SPIN's coupling rows, MAPPO checkpoints, policies left out."""

from __future__ import annotations

from pathlib import Path

import pytest

import spin_policies
from leaderboard.studies.sweeps import DEFAULTS, SweepConfig, build_plan, validate_scenario


def test_default_grids_are_the_papers() -> None:
    assert len(build_plan("run", DEFAULTS["run"]).specs) >= 3 * 4 * 5  # SPIN, APF, CBBA, Lloyd (+ MAPPO)
    stress = build_plan("stress", DEFAULTS["stress"])
    assert {s.n_agents for s in stress.specs} == {25, 50, 75, 100}
    assert {s.seed for s in stress.specs} == {0, 1, 2}
    robust = build_plan(
        "robustness",
        SweepConfig(**{**DEFAULTS["robustness"].__dict__, "policies": ("apf",), "policies_explicit": True}),
    )
    levels = {(s.noise_sigma, s.dropout_rate) for s in robust.specs}
    # One axis at a time, the clean run shared: 5 noise levels + 4 dropout rates.
    assert len(levels) == 9 and all(sigma == 0 or rate == 0 for sigma, rate in levels)
    assert {s.scenario for s in robust.specs} == {"tracking", "multi_goal"}
    assert len(robust.specs) == 2 * 9 * 5


def test_spin_gives_one_row_per_coupling_and_names_a_trained_mapper() -> None:
    cfg = SweepConfig(
        scenarios=("coverage",),
        policies=("spin", "apf"),
        policies_explicit=True,
        seeds=(0,),
        couplings=("product", "interference"),
        mapper="trained",
    )
    specs = build_plan("run", cfg).specs
    assert [(s.policy, s.coupling, s.variant) for s in specs] == [
        ("spin", "product", "mapper=trained"),
        ("spin", "interference", "mapper=trained"),
        ("apf", None, None),
    ]
    assert dict(specs[1].policy_options) == {"coupling": "interference", "mapper": "trained"}


def test_mappo_checkpoints_folder(tmp_path: Path) -> None:
    cfg = SweepConfig(
        scenarios=("tracking", "coverage"),
        policies=("mappo",),
        policies_explicit=True,
        seeds=(0,),
        mappo_checkpoints=str(tmp_path),
    )
    specs = build_plan("run", cfg).specs
    assert [dict(s.policy_options)["checkpoint"] for s in specs] == [
        str(tmp_path / "tracking.pt"),
        str(tmp_path / "coverage.pt"),
    ]
    assert {s.variant for s in specs} == {f"checkpoints={tmp_path}"}


def test_a_default_policy_that_cannot_run_is_left_out_with_a_note(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(spin_policies.POLICIES, "ghost", ("no_such_module_for_tests", "Ghost"))
    cfg = SweepConfig(scenarios=("tracking", "coverage"), policies=("apf", "ghost"), seeds=(0,))
    plan = build_plan("run", cfg)
    assert [s.policy for s in plan.specs] == ["apf", "apf"]
    assert plan.notes == [
        "note: policy 'ghost' left out (all cells): cannot build policy 'ghost': "
        "ModuleNotFoundError: No module named 'no_such_module_for_tests'"
    ]
    # Named explicitly, the same policy is not left out: its cells will fail with that reason.
    named = build_plan(
        "run", SweepConfig(scenarios=("tracking",), policies=("ghost",), policies_explicit=True, seeds=(0,))
    )
    assert [s.policy for s in named.specs] == ["ghost"] and not named.notes


def test_bad_names_are_errors_that_list_the_valid_ones() -> None:
    with pytest.raises(ValueError, match="expected one of .*'coverage'"):
        validate_scenario("dispersion")
    assert validate_scenario("spin/MultiGoal-v0") == "multi_goal"
    with pytest.raises(ValueError, match="expected one of .*'interference'"):
        build_plan("run", SweepConfig(couplings=("entangled",)))
    with pytest.raises(ValueError, match="unknown study"):
        build_plan("tables", SweepConfig())


def test_shipped_mappo_runs_at_every_swarm_size_with_a_note_outside_its_range() -> None:
    plan = build_plan("stress", DEFAULTS["stress"])
    assert {s.policy for s in plan.specs} == {"spin", "apf", "cbba", "lloyd", "mappo"}
    assert not any("mappo" in note for note in plan.notes)  # N = 25 ... 100: validated
    scaling = build_plan("scaling", DEFAULTS["scaling"])  # N = 4 ... 32
    assert {s.n_agents for s in scaling.specs if s.policy == "mappo"} == set(DEFAULTS["scaling"].n_agents)
    (note,) = [n for n in scaling.notes if "mappo" in n]
    assert "validated on N = 10 … 100" in note and "tracking N=4" in note and "N=10" not in note
