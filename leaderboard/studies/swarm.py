"""``spin-leaderboard scaling --preset swarm``: every method from N = 10 to N = 10,000 at the paper's density.

The arena grows with the swarm, ``L = 100·√(N/10)`` (:mod:`leaderboard.evaluation.arena`), so N = 10,000
agents share a ``3,162 × 3,162`` arena at the density of the paper's N = 10 env, and
Coverage's anchors, MultiGoal's goals and Tracking's path scale with it. For every
(scenario, method, N) cell:

1. a **probe** (:mod:`leaderboard.studies.swarm_probe`: a fresh process of its own, under an
   address-space limit) builds the env and the controller and times a few controller steps
   after one untimed step (caches, compilation), in CPU and wall time, and reads the
   process's resident memory. A cell whose probe runs out of memory (``--memory-limit``),
   takes longer than ``--step-limit`` CPU seconds per step, does not finish, or cannot build
   its controller is **skipped**, with the reason in the table; MAPPO runs at every N (its
   shipped checkpoints are validated on N = 10 … 100 and warn outside that range);
2. the cell's **episodes** run through the one evaluator (:func:`leaderboard.execution.parallel.run_sweep`,
   ``--workers`` processes or ``--backend ray``), resumable like every study: the records'
   key holds the arena side;
3. the **table** (:mod:`leaderboard.reports.swarm_report`) gives per cell the controller's time per
   step (CPU and wall, and CPU per agent), the full loop's (controller + env step), the
   probe's memory, and the final task metric as the IQM over seeds with its 95%
   stratified-bootstrap interval (:func:`leaderboard.stats.iqm_interval`); the figure plots
   the controller's cost per step and per agent against N on log-log axes.

Seeds and horizon shrink with N (:data:`SCHEDULE`) so that the preset finishes in about
half an hour on two cores; ``--seeds`` / ``--steps`` set one value for every N. Timings are
reported as CPU time too because wall time on a shared machine measures the other load.
"""

from __future__ import annotations

import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from leaderboard.evaluation.arena import arena_size_for, check_fits
from leaderboard.execution.parallel import run_sweep
from leaderboard.methods import policy_rows
from leaderboard.reports import swarm_report
from leaderboard.storage.store import ResultStore
from leaderboard.studies.swarm_probe import Cell, Limits, Probes
from leaderboard.studies.sweeps import ALL_SCENARIOS, validate_scenario

__all__ = ["PRESET_POLICIES", "SCHEDULE", "Cell", "SwarmConfig", "plan_cells", "run_swarm"]

#: Swarm sizes of the preset.
PRESET_SIZES: tuple[int, ...] = (10, 100, 1_000, 10_000)
#: Seeds and steps per N: fewer of both where one step costs seconds.
SCHEDULE: dict[int, tuple[int, int]] = {10: (5, 120), 100: (5, 120), 1_000: (3, 60), 10_000: (3, 10)}
#: Methods of the preset; MAPPO only where a checkpoint accepts that N.
PRESET_POLICIES: tuple[str, ...] = ("spin", "apf", "cbba", "cbba_local", "lloyd", "mappo")
#: A controller step may take this many CPU seconds in the probe (``--step-limit``).
DEFAULT_STEP_LIMIT = 10.0
#: A probe may grow its process by this many GiB (``--memory-limit``).
DEFAULT_MEMORY_LIMIT_GIB = 6.0
#: A cell's episodes may take this many CPU seconds of controller time, as its probe predicts
#: (``--cell-limit``): what keeps the whole preset within half an hour on 2 cores.
DEFAULT_CELL_LIMIT = 300.0


@dataclass(frozen=True)
class SwarmConfig:
    """The grid and limits of the preset.

    Attributes:
        scenarios: Scenario names.
        policies: Built-in names or ``module:factory``.
        policies_explicit: Whether the user named the policies (then MAPPO is probed everywhere).
        sizes: Swarm sizes.
        schedule: ``N -> (seeds, steps)``; sizes not in it take those of the nearest smaller one.
        first_seed: Seeds are ``first_seed …``.
        density: ``"paper"`` or ``"fixed"`` (:mod:`leaderboard.evaluation.arena`).
        arena_size: One side for every N instead of ``density``.
        couplings: SPIN coupling modes (one row each).
        mapper: SPIN's mapper.
        step_limit: CPU seconds a controller step may take in the probe.
        memory_limit_gib: GiB a probe may add to its process.
        cell_limit: CPU seconds a cell's episodes may take (seeds × steps × the probe's
            controller step); a cell predicted to need more is skipped.
    """

    scenarios: tuple[str, ...] = ALL_SCENARIOS
    policies: tuple[str, ...] = PRESET_POLICIES
    policies_explicit: bool = False
    sizes: tuple[int, ...] = PRESET_SIZES
    schedule: tuple[tuple[int, int, int], ...] = tuple((n, s, t) for n, (s, t) in SCHEDULE.items())
    first_seed: int = 0
    density: str = "paper"
    arena_size: float | None = None
    couplings: tuple[str, ...] = ("product",)
    mapper: str = "paper"
    step_limit: float = DEFAULT_STEP_LIMIT
    memory_limit_gib: float = DEFAULT_MEMORY_LIMIT_GIB
    cell_limit: float = DEFAULT_CELL_LIMIT

    def seeds_and_steps(self, n: int) -> tuple[int, int]:
        """``(seeds, steps)`` of swarm size ``n``."""
        known = sorted(self.schedule)
        row = max((r for r in known if r[0] <= n), default=known[0])
        return row[1], row[2]


def plan_cells(cfg: SwarmConfig) -> list[Cell]:
    """Every (scenario, N, method row) of ``cfg``, in that order.

    Raises:
        ValueError: for an unknown scenario, or a swarm that does not fit its arena.
    """
    flag = f"--arena-size {cfg.arena_size:g}" if cfg.arena_size is not None else f"--density {cfg.density}"
    rows = policy_rows(cfg.policies, cfg.couplings, cfg.mapper)
    cells = []
    for scenario in (validate_scenario(s) for s in cfg.scenarios):
        for n in cfg.sizes:
            side = arena_size_for(scenario, int(n), cfg.density, cfg.arena_size)
            check_fits(scenario, int(n), side, flag)
            seeds, steps = cfg.seeds_and_steps(int(n))
            for row in rows:
                cells.append(
                    Cell(
                        scenario, row["policy"], row["coupling"], row["variant"], row["policy_options"], int(n),
                        side, tuple(range(cfg.first_seed, cfg.first_seed + seeds)), steps,
                    )
                )  # fmt: skip
    return cells


# ----------------------------------------------------------------------------- the preset


def run_swarm(
    cfg: SwarmConfig,
    out: Path,
    *,
    workers: int = 1,
    backend: str = "process",
    address: str | None = None,
    episode_timeout: float | None = None,
    progress: bool = True,
    figures: bool = True,
    report: Any = lambda text: print(text, file=sys.stderr),
) -> tuple[list[dict[str, Any]], int]:
    """Probe, run and tabulate the preset in ``out``; the table rows and the number of failed episodes."""
    cells = plan_cells(cfg)
    probes = Probes(out / "probes.jsonl", Limits(cfg.step_limit, cfg.memory_limit_gib, cfg.policies_explicit))
    probes.run(cells, workers, report)

    def verdict(cell: Cell) -> dict[str, Any]:
        # The cell budget is applied here, not stored with the probe, so that changing it
        # never re-runs a probe.
        record = probes[cell]
        if record.get("skipped") is None:
            need = record["step_cpu_s"] * cell.steps * len(cell.seeds)
            if need > cfg.cell_limit:
                return {
                    **record,
                    "skipped": f"its {len(cell.seeds)} × {cell.steps} steps would take about {need:.0f} s CPU "
                    f"(the probe's {record['step_cpu_s']:.1f} s per step), over the {cfg.cell_limit:g} s cell limit",
                }
        return record

    runnable = [cell for cell in cells if verdict(cell).get("skipped") is None]
    specs = [cell.spec(seed) for cell in runnable for seed in cell.seeds]
    # The probe times the controller only; an episode also steps the env and scores every state.
    slowest = max((probes[c]["step_wall_s"] * c.steps for c in runnable), default=0.0)
    timeout = None if episode_timeout is None else max(episode_timeout, 60.0 + 8 * slowest)
    result = run_sweep(
        specs,
        ResultStore(out / "results.jsonl"),
        workers=workers,
        backend=backend,  # type: ignore[arg-type]
        address=address,
        progress=progress,
        desc="swarm",
        report=report,
        episode_timeout=timeout,
    )
    failed: dict[tuple[Any, ...], str] = {}
    for failure in result.failures:
        f = failure.spec
        failed.setdefault((f.scenario, f.policy, f.coupling, f.variant, f.n_agents), failure.message)
    rows = swarm_report.table_rows(cells, result.records, failed, verdict)
    swarm_report.write_tables(out, rows)
    if figures:
        swarm_report.figure(rows, out / "swarm_scaling.png")
    return rows, len(result.failures)
