"""``spin-leaderboard verify``: re-score a policy on seeds nobody has seen, and compare.

The leaderboard's seeds (0–4) are public, so a submitted policy can be tuned to them. This
check scores the policy again on ``fresh`` seeds drawn from the operating system's
randomness (:mod:`secrets`), distinct from the public ones, and scored through the sweep
runner (isolated workers, third-party code in processes of its own) into a private
temporary store; the seeds reach the output (``fresh_seeds.json``, ``fresh_results.jsonl``)
only after every fresh episode has been scored. The policy never sees an env seed anyway (its
``reset`` gets :func:`leaderboard.sandbox.seeds.policy_seed`), and here that seed is derived
with a secret key too (in ``fresh_seeds.json`` afterwards, so the fresh run can be replayed):
a policy that rebuilds the public episodes from the documented derivation cannot rebuild these,
so whatever it gained that way shows as a ``better`` flag.

Per cell (scenario, method, N, T, σ, r) it compares the IQM of the final task metric over
the public seeds with the fresh seeds:

- ``fresh_iqm`` with its 95% stratified-bootstrap interval (``fresh_iqm_ci_low``/``high``): the
  policy's performance, estimated without the public seeds;
- ``expected_low``/``expected_high``: the 95% range of an IQM over as many seeds as the
  public result has, resampled from the fresh episodes. This is the *fresh interval* the
  public result is tested against: a ``k``-seed result scatters more than the fresh IQM's
  own interval allows (at ``k = 5`` against 30 fresh seeds, √6 ≈ 2.4 times as far), so
  testing against that interval would flag an honest policy in about two cells in five.

A cell is ``flagged`` when the public IQM lies outside the fresh interval; ``side`` says
whether it is ``better`` or ``worse`` than the fresh seeds give (in the metric's own
direction). An honest policy is flagged in about 5% of the cells by chance, half of them on
each side; a policy tuned to the public seeds is flagged on the ``better`` side, and the
summary gives the binomial probability of at least that many ``better`` flags by chance.
"""

from __future__ import annotations

import json
import secrets
import tempfile
import time
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from scipy.stats import binom

from leaderboard.evaluation import metrics as M
from leaderboard.evaluation.evaluate import EpisodeSpec
from leaderboard.execution.parallel import run_sweep
from leaderboard.reports.table_files import format_markdown_table, write_table
from leaderboard.reports.tables import label
from leaderboard.sandbox.seeds import secret_key
from leaderboard.stats import CONFIDENCE, iqm_interval, iqm_range
from leaderboard.storage.files import atomic_write_text
from leaderboard.storage.store import ResultStore, episode_key
from leaderboard.studies.sweeps import DEFAULTS, SweepConfig, build_plan

__all__ = [
    "FRESH_SEED_RANGE",
    "VerifyConfig",
    "Verdict",
    "chance_of_better_flags",
    "compare",
    "draw_fresh_seeds",
    "run_verify",
]

#: Fresh seeds are drawn uniformly from this half-open range (far above any seed the docs use).
FRESH_SEED_RANGE: tuple[int, int] = (1_000_000, 2**31 - 1)
_CELL_FIELDS = ("scenario", "n_agents", "steps", "noise_sigma", "dropout_rate")


@dataclass(frozen=True)
class VerifyConfig:
    """What to verify.

    Attributes:
        policy: A built-in name or ``module:factory``.
        scenarios: Registered scenario names or ids.
        n_agents: Swarm sizes.
        steps: Horizon ``T``.
        public_seeds: The seeds of the public results.
        fresh: Number of fresh seeds.
        confidence: Coverage of every interval.
        density: How the arena grows with ``N`` (:mod:`leaderboard.evaluation.arena`).
        arena_size: One arena side for every ``N`` instead (``None``: from ``density``).
        noise: Observation noise levels σ (each a cell of its own).
        dropout: Coordinate dropout rates (each a cell of its own).
    """

    policy: str
    scenarios: tuple[str, ...] = DEFAULTS["run"].scenarios
    n_agents: tuple[int, ...] = (10,)
    steps: int = 120
    public_seeds: tuple[int, ...] = DEFAULTS["run"].seeds
    fresh: int = 30
    confidence: float = CONFIDENCE
    density: str = "fixed"
    arena_size: float | None = None
    noise: tuple[float, ...] = (0.0,)
    dropout: tuple[float, ...] = (0.0,)

    def __post_init__(self) -> None:
        if not self.noise or not self.dropout:
            raise ValueError(
                f"noise={self.noise!r}, dropout={self.dropout!r} is invalid: expected at least one level each"
            )
        if self.fresh < 2:
            raise ValueError(f"fresh={self.fresh!r} is invalid: expected an integer >= 2")
        if not self.public_seeds:
            raise ValueError("public_seeds is invalid: expected at least one seed")
        if not 0 < self.confidence < 1:
            raise ValueError(f"confidence={self.confidence!r} is invalid: expected a number in (0, 1)")


@dataclass(frozen=True)
class Verdict:
    """The outcome of a verification.

    Attributes:
        rows: One comparison row per cell (see the module docstring).
        fresh_seeds: The seeds drawn.
        failures: Messages of the episodes that failed.
        p_better: Binomial probability of at least as many ``better`` flags by chance.
    """

    rows: list[dict[str, Any]]
    fresh_seeds: list[int]
    failures: list[str]
    p_better: float


def draw_fresh_seeds(count: int, exclude: Iterable[int] = ()) -> list[int]:
    """``count`` distinct seeds from the OS's randomness, none of them in ``exclude``."""
    low, high = FRESH_SEED_RANGE
    taken = set(exclude)
    seeds: list[int] = []
    while len(seeds) < count:
        seed = low + secrets.randbelow(high - low)
        if seed not in taken:
            taken.add(seed)
            seeds.append(seed)
    return seeds


def chance_of_better_flags(better: int, cells: int, confidence: float = CONFIDENCE) -> float:
    """Probability that an honest policy is flagged ``better`` in at least ``better`` of ``cells`` cells.

    An honest cell lands beyond the upper end of its two-sided interval with probability
    ``(1 - confidence) / 2``, independently of the other cells, so the count of ``better`` flags
    is binomial: this is ``P(X >= better)`` for ``X ~ Binomial(cells, (1 - confidence) / 2)``.

    Args:
        better: Cells flagged on the ``better`` side, ``0 <= better <= cells``.
        cells: Cells compared; ``0`` gives NaN (nothing was tested).
        confidence: Coverage of each cell's interval.
    """
    if not 0 <= better <= cells:
        raise ValueError(f"better={better!r} is invalid: expected an integer in [0, cells={cells}]")
    if cells == 0:
        return float("nan")
    return float(binom.sf(better - 1, cells, (1.0 - confidence) / 2.0))


def _score(specs: Sequence[EpisodeSpec], workers: int) -> tuple[list[dict[str, Any]], list[str]]:
    """Score the fresh episodes through the sweep runner (its isolated workers and timeouts).

    The runner appends each record to a store as it lands; that store lives in a private
    temporary folder (mode 0700) that is deleted afterwards, so no fresh seed reaches the
    output before every episode is scored.
    """
    with tempfile.TemporaryDirectory(prefix="spin-verify-") as private:
        result = run_sweep(
            specs, ResultStore(Path(private) / "fresh.jsonl"), workers=workers, progress=False, report=lambda _: None
        )
    return result.records, sorted({f.message for f in result.failures})


def _cell(record: Mapping[str, Any]) -> tuple[Any, ...]:
    return (*(record.get(f) for f in _CELL_FIELDS), label(record))


def compare(
    public: Sequence[Mapping[str, Any]], fresh: Sequence[Mapping[str, Any]], confidence: float = CONFIDENCE
) -> list[dict[str, Any]]:
    """One row per cell that both sets of records have (see the module docstring)."""
    by_cell: dict[tuple[Any, ...], tuple[list[float], list[float]]] = {}
    for which, records in ((0, public), (1, fresh)):
        for r in records:
            by_cell.setdefault(_cell(r), ([], []))[which].append(float(r["final"]))
    rows = []
    for key, (pub, new) in by_cell.items():
        if not pub or not new:
            continue
        scenario, n, steps, sigma, rate, method = key
        ours, theirs = iqm_interval(pub, confidence=confidence), iqm_interval(new, confidence=confidence)
        expected = iqm_range(new, len(pub), confidence=confidence)
        outside = not expected[0] <= ours.point <= expected[1]
        higher = ours.point > expected[1]
        better = higher == M.higher_is_better(scenario)
        rows.append(
            {
                "scenario": scenario,
                "method": method,
                "n_agents": n,
                "steps": steps,
                "noise_sigma": sigma,
                "dropout_rate": rate,
                "public_seeds": len(pub),
                "public_iqm": ours.point,
                "fresh_seeds": len(new),
                "fresh_iqm": theirs.point,
                "fresh_iqm_ci_low": theirs.low,
                "fresh_iqm_ci_high": theirs.high,
                "expected_low": expected[0],
                "expected_high": expected[1],
                "flagged": outside,
                "side": ("better" if better else "worse") if outside else "",
            }
        )
    return rows


def _public_records(cfg: VerifyConfig, public_dir: Path | None, out: Path, workers: int, progress: bool) -> Any:
    plan = build_plan(
        "run",
        SweepConfig(
            scenarios=cfg.scenarios,
            policies=(cfg.policy,),
            policies_explicit=True,
            seeds=cfg.public_seeds,
            n_agents=cfg.n_agents,
            steps=cfg.steps,
            density=cfg.density,
            arena_size=cfg.arena_size,
            noise=cfg.noise,
            dropout=cfg.dropout,
        ),
    )
    if public_dir is None:
        result = run_sweep(
            plan.specs, ResultStore(out / "public" / "results.jsonl"), workers=workers, progress=progress, desc="public"
        )
        return plan, result.records, [f.message for f in result.failures]
    path = public_dir / "results.jsonl"
    if not path.is_file():
        raise ValueError(f"--public {public_dir} is invalid: it has no results.jsonl")
    wanted = {episode_key(s.key_fields()) for s in plan.specs}
    records = [r for r in ResultStore(path).load(strict=False).records if episode_key(r) in wanted]
    if not records:
        raise ValueError(f"--public {public_dir} holds no episode of policy {cfg.policy!r} in the cells asked for")
    return plan, records, []


def run_verify(
    cfg: VerifyConfig,
    out: str | Path,
    *,
    public_dir: str | Path | None = None,
    workers: int = 1,
    progress: bool = False,
    report: Callable[[str], None] = print,
) -> Verdict:
    """Score ``cfg.policy`` on public and fresh seeds, compare, and write the outputs into ``out``.

    Args:
        cfg: What to verify.
        out: Output folder: ``verify.csv``, ``verify.md``, ``fresh_seeds.json``,
            ``fresh_results.jsonl`` (and ``public/results.jsonl`` when the public episodes
            are run here).
        public_dir: A results folder whose ``results.jsonl`` holds the policy's public-seed
            episodes; default: run them here.
        workers: Local processes.
        progress: Show a progress bar for the public episodes.
        report: Where progress lines go.
    """
    folder = Path(out)
    plan, public, failures = _public_records(
        cfg, None if public_dir is None else Path(public_dir), folder, workers, progress
    )
    seeds = draw_fresh_seeds(cfg.fresh, exclude=cfg.public_seeds)
    # The policies' seeds are derived with a secret key too: with the public one, a policy could
    # search the seed range for the env seed its own seed came from.
    key = secret_key()
    cells = list(dict.fromkeys(replace(s, seed=0) for s in plan.specs))
    specs = [replace(cell, seed=seed, seed_key=key) for cell in cells for seed in seeds]
    report(f"scoring {cfg.policy} on {len(seeds)} fresh seeds x {len(cells)} cells ({len(specs)} episodes)")
    start = time.perf_counter()
    fresh, errors = _score(specs, workers)
    failures += errors
    # Scoring is over: only now may the seeds reach the disk.
    folder.mkdir(parents=True, exist_ok=True)
    atomic_write_text(folder / "fresh_results.jsonl", "".join(json.dumps(r) + "\n" for r in fresh))
    atomic_write_text(
        folder / "fresh_seeds.json",
        json.dumps(
            {
                "seeds": seeds,
                "source": "secrets.randbelow (the OS's randomness)",
                "range": FRESH_SEED_RANGE,
                "policy_seed_key": key.hex(),
            }
        )
        + "\n",
    )
    rows = compare(public, fresh, cfg.confidence)
    better = sum(1 for r in rows if r["side"] == "better")
    p_better = chance_of_better_flags(better, len(rows), cfg.confidence)
    if rows:
        write_table(folder / "verify.csv", rows)
        write_table(folder / "verify.md", markdown_rows(rows))
    report(f"fresh episodes scored in {time.perf_counter() - start:.1f} s")
    return Verdict(rows, seeds, failures, p_better)


def markdown_rows(rows: Sequence[Mapping[str, Any]]) -> list[dict[str, Any]]:
    """The ``verify.md`` rows: public vs fresh IQM per cell, with the verdict."""
    return [
        {
            "Scenario": r["scenario"],
            "Method": r["method"],
            "N": r["n_agents"],
            "Public IQM": f"{r['public_iqm']:.3f} ({r['public_seeds']} seeds)",
            "Fresh IQM [95% CI]": f"{r['fresh_iqm']:.3f} [{r['fresh_iqm_ci_low']:.3f}, {r['fresh_iqm_ci_high']:.3f}]",
            "Fresh interval": f"[{r['expected_low']:.3f}, {r['expected_high']:.3f}]",
            "Flag": f"outside ({r['side']})" if r["flagged"] else "",
        }
        for r in rows
    ]


def summary(verdict: Verdict) -> str:
    """The closing lines printed by the CLI."""
    rows = verdict.rows
    flagged = [r for r in rows if r["flagged"]]
    better = sum(1 for r in flagged if r["side"] == "better")
    text = format_markdown_table(markdown_rows(rows)) if rows else "no cell to compare\n"
    return text + (
        f"\n{len(flagged)} of {len(rows)} cells flagged ({better} better on the public seeds than on fresh ones; "
        f"P(>= {better} such flags by chance) = {verdict.p_better:.3g})"
    )
