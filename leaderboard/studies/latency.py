"""``spin-leaderboard latency``: what a controller costs per step, in time and in memory.

For every (method, scenario, N) cell the controller runs ``trials`` episodes of ``steps``
steps (seeds ``first_seed …``), one cell after the other, in this process (a third-party
policy in a fresh process of its own, so that its code never runs here), and every
``policy.act`` call is timed; the first ``warmup`` steps of each trial are left out (caches,
lazy imports, Numba compilation). Measured per cell:

- ``p50_ms``, ``p99_ms``, ``mean_ms``: wall-clock time of one ``act`` over the kept steps of
  every trial (``time.perf_counter_ns``);
- ``p50_cpu_ms``, ``p99_cpu_ms``: CPU time of the process over the same calls
  (``time.process_time_ns``; above the wall time when a controller runs threads);
- ``peak_memory_bytes``: the largest transient of one ``act``, the ``tracemalloc`` peak
  during the call above the traced memory before it, over one extra traced trial (tracing
  slows Python down, so it never overlaps the timed trials);
- ``episode_peak_memory_bytes``: the traced peak of that trial from before the policy is
  built to the end (policy state, env observations and every transient);
- ``state_bytes``: bytes of the NumPy arrays and torch tensors that the controller object
  holds after an episode (weights included), found by walking its attributes.

An env of more than about 290 agents does not fit the default 100 × 100 arena at its start
density limit; ``--arena-size`` enlarges it (``--n 1000 --arena-size 320`` keeps N = 100's
density). ``tracemalloc`` sees NumPy's and Python's allocations; torch tensors (MAPPO's activations)
and Numba's own allocations bypass it, so for those the peaks are lower bounds and
``state_bytes`` is the better measure. Outputs in ``--out``: ``latency.csv`` (columns
``method, scenario, n_agents, p50_ms, p99_ms, peak_memory_bytes`` first), ``latency.md``,
``latency.png``, ``results.jsonl`` (one record per timed trial with every step's wall and CPU
time) and ``study.json``.
"""

from __future__ import annotations

import gc
import json
import multiprocessing
import time
import tracemalloc
import types
from collections.abc import Callable, Mapping, Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import matplotlib.pyplot as plt
import numpy as np

import spin_envs
from leaderboard.evaluation.arena import arena_size_for
from leaderboard.evaluation.evaluate import provenance
from leaderboard.evaluation.scenarios import ordered_scenarios, scenario_label
from leaderboard.reports.figures import method_colours  # the same colour per method as every other figure
from leaderboard.reports.table_files import format_markdown_table, write_table
from leaderboard.sandbox.factories import build_policy, display_name, is_third_party
from leaderboard.storage.files import atomic_write_text
from leaderboard.studies.sweeps import DEFAULT_POLICIES, ROBUSTNESS_SCENARIOS, validate_scenario

__all__ = ["CSV_COLUMNS", "DEFAULT_SCENARIOS", "Cell", "LatencyConfig", "measure", "plan", "run_latency", "state_bytes"]

#: The released implementation's study: Tracking and Multi-Goal (the scenarios of the paper's Figs 5–6).
DEFAULT_SCENARIOS: tuple[str, ...] = ROBUSTNESS_SCENARIOS
#: Column order of ``latency.csv``.
CSV_COLUMNS: tuple[str, ...] = (
    "method", "scenario", "n_agents", "p50_ms", "p99_ms", "peak_memory_bytes",
    "label", "arena_size", "mean_ms", "p50_cpu_ms", "p99_cpu_ms", "episode_peak_memory_bytes", "state_bytes",
    "trials", "steps", "warmup", "samples",
)  # fmt: skip


@dataclass(frozen=True)
class LatencyConfig:
    """The grid and protocol of a latency study.

    Attributes:
        scenarios: Registered scenario names or ids.
        policies: Built-in names or ``module:factory``.
        policies_explicit: Whether the user named the policies (then none is left out).
        n_agents: Swarm sizes.
        trials: Timed episodes per cell.
        steps: Steps per episode.
        warmup: Leading steps of each episode left out of the timings.
        first_seed: Seed of the first trial (trial ``i`` uses ``first_seed + i``).
        arena_size: Arena side ``L`` for every env; ``None``: from ``density``.
        density: ``"fixed"`` (each scenario's default arena) or ``"paper"`` (``L = 100·√(N/10)``,
            :mod:`leaderboard.evaluation.arena`).
    """

    scenarios: tuple[str, ...] = DEFAULT_SCENARIOS
    policies: tuple[str, ...] = DEFAULT_POLICIES
    policies_explicit: bool = False
    n_agents: tuple[int, ...] = (10,)
    trials: int = 5
    steps: int = 120
    warmup: int = 10
    first_seed: int = 0
    arena_size: float | None = None
    density: str = "fixed"

    def __post_init__(self) -> None:
        if self.trials < 1:
            raise ValueError(f"trials={self.trials!r} is invalid: expected an integer >= 1")
        if not 0 <= self.warmup < self.steps:
            raise ValueError(f"warmup={self.warmup!r} is invalid: expected 0 <= warmup < steps={self.steps}")
        if self.arena_size is not None and not self.arena_size > 0:
            raise ValueError(f"arena_size={self.arena_size!r} is invalid: expected None or a number > 0")


@dataclass(frozen=True)
class Cell:
    """One controller in one env.

    Attributes:
        scenario: Scenario short name.
        policy: Built-in name or ``module:factory``.
        n_agents: Swarm size.
        steps: Steps per episode.
        arena_size: Arena side; ``None``: the scenario's default.
    """

    scenario: str
    policy: str
    n_agents: int
    steps: int
    arena_size: float | None = None

    def make_env(self) -> Any:
        """The cell's parallel env (no stress wrappers)."""
        overrides: dict[str, Any] = {} if self.arena_size is None else {"arena_size": float(self.arena_size)}
        return spin_envs.make(self.scenario, n_agents=self.n_agents, max_cycles=self.steps, **overrides)

    def build(self, env: Any) -> Any:
        """The cell's controller for ``env``."""
        return build_policy(self.policy, env)


def state_bytes(obj: Any) -> int:
    """Bytes of the NumPy arrays and torch tensors reachable from ``obj``'s attributes.

    Walks instance dicts and slots, mappings and sequences (each object once); modules,
    classes and functions are not entered, so shared code is not counted as state.
    """
    seen: set[int] = set()
    stack, total = [obj], 0
    skip = (types.ModuleType, type, types.FunctionType, types.BuiltinFunctionType, types.MethodType)
    while stack:
        item = stack.pop()
        if id(item) in seen or item is None or isinstance(item, (str, bytes, int, float, complex, *skip)):
            continue
        seen.add(id(item))
        if isinstance(item, np.ndarray):
            total += item.nbytes
        elif callable(getattr(item, "element_size", None)) and callable(getattr(item, "nelement", None)):
            total += int(item.element_size()) * int(item.nelement())  # a torch tensor, without importing torch
        elif isinstance(item, Mapping):
            stack.extend(item.values())
        elif isinstance(item, (list, tuple, set, frozenset)):
            stack.extend(item)
        else:
            stack.extend(getattr(item, "__dict__", {}).values())
            slots = (s for cls in type(item).__mro__ for s in getattr(cls, "__slots__", ()))
            stack.extend(getattr(item, s) for s in slots if isinstance(s, str) and hasattr(item, s))
    return total


def _timed_trial(cell: Cell, seed: int, warmup: int) -> tuple[list[float], list[float], Any]:
    """Wall and CPU milliseconds of every ``act`` after the warm-up, and the policy afterwards."""
    env = cell.make_env()
    try:
        policy = cell.build(env)
        obs, _ = env.reset(seed=seed)
        policy.reset(seed)
        gc.collect()  # garbage from building the policy is not the controller's to pay for
        wall, cpu = [], []
        for t in range(cell.steps):
            c0, w0 = time.process_time_ns(), time.perf_counter_ns()
            actions = policy.act(obs)
            w1, c1 = time.perf_counter_ns(), time.process_time_ns()
            if t >= warmup:
                wall.append((w1 - w0) / 1e6)
                cpu.append((c1 - c0) / 1e6)
            obs, *_ = env.step(actions)
        return wall, cpu, policy
    finally:
        env.close()


def _traced_trial(cell: Cell, seed: int) -> tuple[int, int]:
    """``(peak_memory_bytes, episode_peak_memory_bytes)`` of one episode under ``tracemalloc``."""
    env = cell.make_env()
    tracemalloc.start()
    try:
        start = tracemalloc.get_traced_memory()[0]
        tracemalloc.reset_peak()
        policy = cell.build(env)
        obs, _ = env.reset(seed=seed)
        policy.reset(seed)
        step_peak, episode_peak = 0, tracemalloc.get_traced_memory()[1]
        for _ in range(cell.steps):
            before = tracemalloc.get_traced_memory()[0]
            episode_peak = max(episode_peak, tracemalloc.get_traced_memory()[1])
            tracemalloc.reset_peak()
            actions = policy.act(obs)
            peak = tracemalloc.get_traced_memory()[1]
            step_peak = max(step_peak, peak - before)
            obs, *_ = env.step(actions)
        episode_peak = max(episode_peak, tracemalloc.get_traced_memory()[1])
        return int(step_peak), int(episode_peak - start)
    finally:
        tracemalloc.stop()
        env.close()


def measure(cell: Cell, cfg: LatencyConfig) -> tuple[dict[str, Any], list[dict[str, Any]]]:
    """One cell: its ``latency.csv`` row and one raw record per timed trial.

    Args:
        cell: The controller and env.
        cfg: The protocol (trials, warm-up, seeds).
    """
    wall: list[float] = []
    cpu: list[float] = []
    trials = []
    policy: Any = None
    fields = {"scenario": cell.scenario, "policy": cell.policy, "n_agents": cell.n_agents, "steps": cell.steps}
    for seed in range(cfg.first_seed, cfg.first_seed + cfg.trials):
        w, c, policy = _timed_trial(cell, seed, cfg.warmup)
        wall += w
        cpu += c
        trials.append(
            {**fields, "seed": seed, "arena_size": cell.arena_size, "warmup": cfg.warmup}
            | {"wall_ms": w, "cpu_ms": c, **provenance()}
        )
    step_peak, episode_peak = _traced_trial(cell, cfg.first_seed)
    w_arr, c_arr = np.asarray(wall), np.asarray(cpu)
    coupling = getattr(getattr(policy, "config", None), "coupling", None)  # SPIN's mode, as evaluate() reads it
    row = {
        "method": cell.policy,
        "scenario": cell.scenario,
        "n_agents": cell.n_agents,
        "p50_ms": float(np.percentile(w_arr, 50)),
        "p99_ms": float(np.percentile(w_arr, 99)),
        "peak_memory_bytes": step_peak,
        "label": display_name(cell.policy, coupling if isinstance(coupling, str) else None),
        "arena_size": cell.arena_size,
        "mean_ms": float(w_arr.mean()),
        "p50_cpu_ms": float(np.percentile(c_arr, 50)),
        "p99_cpu_ms": float(np.percentile(c_arr, 99)),
        "episode_peak_memory_bytes": episode_peak,
        "state_bytes": state_bytes(policy),
        "trials": cfg.trials,
        "steps": cfg.steps,
        "warmup": cfg.warmup,
        "samples": int(w_arr.size),
    }
    return row, trials


def _measure_apart(cell: Cell, cfg: LatencyConfig) -> tuple[dict[str, Any], list[dict[str, Any]]]:
    """:func:`measure` in a fresh process: third-party code never runs in the main process."""
    with ProcessPoolExecutor(max_workers=1, mp_context=multiprocessing.get_context("spawn")) as pool:
        return pool.submit(measure, cell, cfg).result()


def _md_rows(rows: Sequence[Mapping[str, Any]]) -> list[dict[str, Any]]:
    return [
        {
            "Scenario": r["scenario"],
            "Method": r["label"],
            "N": r["n_agents"],
            "p50 ms": r["p50_ms"],
            "p99 ms": r["p99_ms"],
            "p50 CPU ms": r["p50_cpu_ms"],
            "Peak step KiB": r["peak_memory_bytes"] / 1024,
            "Peak episode KiB": r["episode_peak_memory_bytes"] / 1024,
            "State KiB": r["state_bytes"] / 1024,
        }
        for r in rows
    ]


def plan(cfg: LatencyConfig, report: Callable[[str], None] = print) -> list[Cell]:
    """The cells of ``cfg``, leaving out (with a note) a default policy that cannot be built for one.

    A policy the user named explicitly is never left out: its cell fails when it is measured.
    """
    cells: list[Cell] = []
    left_out: dict[str, list[str]] = {}
    for scenario in dict.fromkeys(validate_scenario(s) for s in cfg.scenarios):
        for n, policy in ((n, p) for n in cfg.n_agents for p in dict.fromkeys(cfg.policies)):
            side = cfg.arena_size
            if cfg.density != "fixed" or side is not None:
                side = arena_size_for(scenario, int(n), cfg.density, cfg.arena_size)
            cell = Cell(scenario, policy, int(n), cfg.steps, side)
            if not cfg.policies_explicit:
                try:
                    env = cell.make_env()
                    cell.build(env)
                    env.close()
                except Exception as err:  # the reason goes into the note
                    left_out.setdefault(policy, []).append(f"{scenario} N={n}: {str(err).splitlines()[0]}")
                    continue
            cells.append(cell)
    for policy, reasons in left_out.items():
        report(f"note: policy {policy!r} left out of {len(reasons)} cells: {'; '.join(reasons)}")
    return cells


def run_latency(
    cfg: LatencyConfig, out: str | Path, *, figures: bool = True, report: Callable[[str], None] = print
) -> tuple[list[dict[str, Any]], list[str]]:
    """Measure every cell of ``cfg`` and write the outputs of the module docstring into ``out``.

    A default policy that cannot be built for a cell (MAPPO without a checkpoint) is left out with a
    note (see :func:`plan`); a policy named explicitly that fails is reported as a failed cell.

    Returns:
        The ``latency.csv`` rows and the failure messages.
    """
    rows, raw, failures = [], [], []
    for cell in plan(cfg, report):
        try:
            row, trials = (_measure_apart if is_third_party(cell.policy) else measure)(cell, cfg)
        except Exception as err:  # one broken controller must not stop the study
            failures.append(f"{cell.policy} on {cell.scenario} N={cell.n_agents}: {type(err).__name__}: {err}")
            continue
        rows.append(row)
        raw += trials
        report(f"{row['label']:>12} {row['scenario']:>10} N={row['n_agents']:<5} p50 {row['p50_ms']:.3f} ms")
    folder = Path(out)
    folder.mkdir(parents=True, exist_ok=True)
    if rows:
        write_table(folder / "latency.csv", rows, CSV_COLUMNS)
        write_table(folder / "latency.md", _md_rows(rows))
        atomic_write_text(folder / "results.jsonl", "".join(json.dumps(r) + "\n" for r in raw))
        if figures:
            latency_figure(rows, folder / "latency.png")
    return rows, failures


def markdown(rows: Sequence[Mapping[str, Any]]) -> str:
    """The printed table of a study's rows."""
    return format_markdown_table(_md_rows(rows))


def latency_figure(rows: Sequence[Mapping[str, Any]], path: str | Path) -> Path:
    """Per scenario: p50 (bar or line) and p99 (whisker or dashed line) per method, and the memory."""
    scenarios = ordered_scenarios(r["scenario"] for r in rows)
    methods = list(dict.fromkeys(r["label"] for r in rows))
    colours = method_colours(methods)
    sizes = sorted({r["n_agents"] for r in rows})
    fig, axes = plt.subplots(2, len(scenarios), figsize=(5.0 * len(scenarios), 7.0), squeeze=False)
    for col, scenario in enumerate(scenarios):
        sub = [r for r in rows if r["scenario"] == scenario]
        top, bottom = axes[0, col], axes[1, col]
        if len(sizes) > 1:
            for m in methods:
                g = sorted((r for r in sub if r["label"] == m), key=lambda r: r["n_agents"])
                ns = [r["n_agents"] for r in g]
                top.plot(ns, [r["p50_ms"] for r in g], marker="o", color=colours[m], label=f"{m} p50")
                top.plot(ns, [r["p99_ms"] for r in g], ls="--", color=colours[m], alpha=0.7)
                top.plot(ns, [r["p50_cpu_ms"] for r in g], ls=":", marker="x", color=colours[m], alpha=0.9)
                bottom.plot(ns, [r["state_bytes"] / 1024 for r in g], marker="o", color=colours[m], label=m)
            for ax in (top, bottom):
                ax.set_xscale("log")
                ax.set_xlabel("N agents")
        else:
            names = [m for m in methods if any(r["label"] == m for r in sub)]
            by_label = {r["label"]: r for r in sub}
            x = np.arange(len(names))
            p50 = np.array([by_label[m]["p50_ms"] for m in names])
            p99 = np.array([by_label[m]["p99_ms"] for m in names])
            top.bar(x, p50, color=[colours[m] for m in names])
            top.errorbar(x, p50, yerr=[np.zeros_like(p50), p99 - p50], fmt="none", ecolor="k", capsize=4)
            top.scatter(x, [by_label[m]["p50_cpu_ms"] for m in names], marker="x", color="k", zorder=3, label="p50 CPU")
            top.legend(fontsize=7)
            width = 0.4
            bottom.bar(x - width / 2, [by_label[m]["peak_memory_bytes"] / 1024 for m in names], width, color="0.55")
            bottom.bar(x + width / 2, [by_label[m]["state_bytes"] / 1024 for m in names], width, color="0.25")
            bottom.legend(["peak per step (tracemalloc)", "controller state"], fontsize=7)
            for ax in (top, bottom):
                ax.set_xticks(x, names, rotation=20)
        top.set_yscale("log")
        top.set_ylabel(
            "controller step, wall ms (bar p50, whisker p99)"
            if len(sizes) == 1
            else "ms (wall p50; p99 dashed; CPU p50 dotted)"
        )
        top.set_title(f"{scenario_label(scenario)}" + (f", N = {sizes[0]}" if len(sizes) == 1 else ""))
        bottom.set_yscale("log")
        bottom.set_ylabel("KiB" if len(sizes) == 1 else "controller state KiB")
        for ax in (top, bottom):
            ax.grid(alpha=0.3, which="both", axis="y")
    if len(sizes) > 1:
        axes[0, 0].legend(fontsize=7)
    fig.suptitle("Controller latency after warm-up and memory per method")
    fig.tight_layout()
    target = Path(path)
    fig.savefig(target, dpi=110, bbox_inches="tight")
    plt.close(fig)
    return target
