"""``spin-leaderboard budget``: a trainer's final task metric against its training frames.

Each snapshot of a training run (a policy saved at some fraction of the budget) is scored by
the common evaluator on the leaderboard's seeds, like any other policy, and drawn as a curve
against the frames it was trained for, with the hand-written controllers (SPIN, APF, CBBA
and Lloyd by default) as horizontal reference lines on the same seeds. Every point and line
is the interquartile mean of the final metric with its 95% stratified-bootstrap interval
(:mod:`leaderboard.stats`).

Snapshots come from either source, so that any trainer's snapshots plot the same way:

- a folder of MAPPO policy checkpoints (``spin-mappo-train --snapshots K`` writes
  ``OUT/snapshots/frames_{frames:09d}.pt``), scored with the built-in ``mappo`` policy and
  ``checkpoint=PATH``; each file's scenario, swarm size and frames are read from it;
- ``FRAMES=module:factory`` entries, one per snapshot, scored on every scenario asked for.

A snapshot's record carries ``variant = "budget LABEL frames=F[ checkpoint=PATH]"``, which
is how the table and the figure find its curve and its frames again.
"""

from __future__ import annotations

import itertools
import re
import sys
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from leaderboard.evaluation import metrics as M
from leaderboard.evaluation.evaluate import EpisodeSpec
from leaderboard.evaluation.scenarios import metric_axis_label, ordered_scenarios, resolve, scenario_label
from leaderboard.execution.parallel import run_sweep
from leaderboard.methods import TRAINER_METHOD, method_entry
from leaderboard.reports.figures import method_colours
from leaderboard.reports.table_files import write_study_tables
from leaderboard.reports.tables import label as method_label
from leaderboard.sandbox.factories import MAX_CHECKPOINT_BYTES, read_regular_file, validate_policy_name
from leaderboard.stats import Interval, iqm_interval, versus
from leaderboard.storage.manifest import write_manifest
from leaderboard.storage.store import ResultStore
from leaderboard.studies.base import EXIT_FAILED_CELLS, EXIT_NOTHING_WRITTEN, EXIT_OK, RunOptions
from leaderboard.studies.sweeps import ALL_SCENARIOS, SweepConfig, build_plan

__all__ = [
    "DEFAULT_REFERENCES",
    "PRESET_SEEDS",
    "BudgetConfig",
    "Snapshot",
    "budget_cells",
    "budget_figure",
    "budget_plan",
    "budget_table",
    "parse_snapshot",
    "run_budget",
    "snapshots_from_folder",
]

#: The hand-written controllers drawn as reference lines.
DEFAULT_REFERENCES: tuple[str, ...] = ("spin", "apf", "cbba", "lloyd")
#: ``--preset``: seeds per point. ``default`` is the leaderboard's five; ``full`` 30.
PRESET_SEEDS: Mapping[str, int] = {"quick": 2, "default": 5, "full": 30}
#: Where ``spin-mappo-train --snapshots K`` puts its snapshots inside the run folder.
SNAPSHOT_DIR = "snapshots"
#: The training state of a run folder, which is not a snapshot.
TRAINING_CHECKPOINT = "checkpoint.pt"
_VARIANT = re.compile(r"^budget (?P<label>[^=]+) frames=(?P<frames>\d+)(?: checkpoint=(?P<path>.+))?$")


@dataclass(frozen=True)
class Snapshot:
    """One point of a training curve.

    Attributes:
        label: The curve it belongs to (``"MAPPO"``; no ``=`` in it).
        frames: Training frames the policy had seen when it was saved (>= 0).
        policy: ``"mappo"`` (with ``checkpoint``) or a ``module:factory``.
        checkpoint: The MAPPO policy checkpoint file; ``None`` for a factory.
        scenario: The scenario it was trained on; ``None``: every scenario of the study.
        n_agents: The swarm size it was trained at; ``None``: unknown (a factory).
    """

    label: str
    frames: int
    policy: str = TRAINER_METHOD
    checkpoint: str | None = None
    scenario: str | None = None
    n_agents: int | None = None

    def __post_init__(self) -> None:
        if not self.label.strip() or "=" in self.label or self.label != self.label.strip():
            raise ValueError(f"label={self.label!r} is invalid: expected a non-empty name without '=' or edge spaces")
        if isinstance(self.frames, bool) or not isinstance(self.frames, int) or self.frames < 0:
            raise ValueError(f"frames={self.frames!r} is invalid: expected an integer >= 0")
        validate_policy_name(self.policy)
        if method_entry(self.policy).needs_checkpoint != (self.checkpoint is not None):
            raise ValueError(
                f"policy={self.policy!r} with checkpoint={self.checkpoint!r} is invalid: "
                "a MAPPO snapshot needs its checkpoint file, a module:factory takes none"
            )

    @property
    def variant(self) -> str:
        """The ``variant`` of its records (parsed back by :func:`parse_variant`)."""
        tail = f" checkpoint={self.checkpoint}" if self.checkpoint is not None else ""
        return f"budget {self.label} frames={self.frames}{tail}"


def parse_variant(variant: str | None) -> tuple[str, int] | None:
    """``(label, frames)`` of a snapshot's record variant, ``None`` for a reference's record."""
    match = _VARIANT.match(variant or "")
    return (match["label"], int(match["frames"])) if match else None


def parse_snapshot(text: str, label: str) -> Snapshot:
    """A ``FRAMES=module:factory`` entry of ``--snapshot`` as a :class:`Snapshot` of curve ``label``.

    Raises:
        ValueError: naming the entry and the expected form.
    """
    frames, sep, factory = text.partition("=")
    if not sep or not frames.strip().isdigit() or ":" not in factory:
        raise ValueError(f"--snapshot {text!r} is invalid: expected FRAMES=module:factory, e.g. 96000=my_pkg:make")
    return Snapshot(label, int(frames), policy=validate_policy_name(factory.strip()))


def snapshots_from_folder(folder: str | Path, label: str = "MAPPO") -> list[Snapshot]:
    """The MAPPO policy checkpoints of a run folder (``DIR/snapshots/*.pt``) or of a folder of them.

    Each file is read and validated (``mappo_training.checkpoint.load_checkpoint``, which needs
    torch); its ``scenario``, ``n_agents`` and ``frames`` fields place it on its curve.

    Raises:
        ValueError: if the folder holds no checkpoint, a file is not a valid policy checkpoint,
            lacks its ``frames``, or two files of one scenario claim the same frames.
    """
    root = Path(folder)
    where = root / SNAPSHOT_DIR if (root / SNAPSHOT_DIR).is_dir() else root
    files = sorted(p for p in where.glob("*.pt") if p.name != TRAINING_CHECKPOINT)
    if not files:
        raise ValueError(
            f"--runs {folder} is invalid: it holds no snapshot (expected {root}/{SNAPSHOT_DIR}/frames_*.pt from "
            "spin-mappo-train --snapshots K, or a folder of .pt policy checkpoints)"
        )
    try:
        from mappo_training.checkpoint import CheckpointError, load_checkpoint
    except ImportError as err:
        raise ValueError(f"--runs {folder}: reading MAPPO checkpoints needs mappo_training and torch ({err})") from None
    out: list[Snapshot] = []
    seen: dict[tuple[str, int], Path] = {}
    for path in files:
        try:
            read_regular_file(path, MAX_CHECKPOINT_BYTES, "checkpoint")  # no FIFO, device or huge file
        except (OSError, ValueError) as err:
            raise ValueError(f"--runs {folder}: {err}") from None
        try:
            payload = load_checkpoint(path)
        except CheckpointError as err:
            raise ValueError(f"--runs {folder}: {err}") from None
        frames = payload.get("frames")
        if frames is None:
            raise ValueError(
                f"--runs {folder}: checkpoint {path} has frames=None: expected the frames it was trained on"
            )
        key = (str(payload["scenario"]), int(frames))
        if key in seen:
            raise ValueError(f"--runs {folder}: {seen[key]} and {path} both hold {key[0]} at frames={key[1]}")
        seen[key] = path
        out.append(Snapshot(label, int(frames), TRAINER_METHOD, str(path), key[0], int(payload["n_agents"])))
    return out


@dataclass(frozen=True)
class BudgetConfig:
    """The grid of the budget study.

    Attributes:
        snapshots: The snapshots of every curve.
        scenarios: Scenarios to score; a snapshot with a scenario of its own runs only there.
        references: Policies drawn as horizontal lines (built-in names or ``module:factory``).
        seeds: Episode seeds (the leaderboard's: 0 … 4).
        n_agents: Swarm size ``N``.
        steps: Horizon ``T``.
    """

    snapshots: tuple[Snapshot, ...]
    scenarios: tuple[str, ...] = ALL_SCENARIOS
    references: tuple[str, ...] = DEFAULT_REFERENCES
    seeds: tuple[int, ...] = (0, 1, 2, 3, 4)
    n_agents: int = 10
    steps: int = 120

    def __post_init__(self) -> None:
        if not self.snapshots:
            raise ValueError("snapshots=() is invalid: expected at least one snapshot (--runs DIR or --snapshot)")
        if not self.seeds:
            raise ValueError("seeds=() is invalid: expected at least one seed")
        object.__setattr__(self, "scenarios", tuple(resolve(s).name for s in self.scenarios))
        for name in self.references:
            validate_policy_name(name)
        for snap in self.snapshots:
            if snap.n_agents is not None and snap.n_agents != self.n_agents:
                raise ValueError(
                    f"n_agents={self.n_agents} is invalid for snapshot {snap.checkpoint or snap.policy}: it was trained "
                    f"at N = {snap.n_agents} (pass --n {snap.n_agents})"
                )
        if not any(s.scenario is None or s.scenario in self.scenarios for s in self.snapshots):
            trained = sorted({str(s.scenario) for s in self.snapshots})
            raise ValueError(f"scenarios={list(self.scenarios)} is invalid: the snapshots are for {trained}")

    def scenarios_run(self) -> list[str]:
        """The scenarios with at least one snapshot, in registration order."""
        return [s for s in self.scenarios if any(x.scenario in (None, s) for x in self.snapshots)]


def budget_plan(cfg: BudgetConfig) -> list[EpisodeSpec]:
    """Every snapshot and reference × scenario × seed; a reference's episodes are the ``run`` study's."""
    scenarios = cfg.scenarios_run()
    refs = build_plan(
        "run",
        SweepConfig(
            scenarios=tuple(scenarios),
            policies=cfg.references,
            policies_explicit=True,
            seeds=cfg.seeds,
            n_agents=(cfg.n_agents,),
            steps=cfg.steps,
        ),
    ).specs
    specs: list[EpisodeSpec] = []
    for scenario in scenarios:
        for snap in sorted(cfg.snapshots, key=lambda s: (s.label, s.frames)):
            if snap.scenario not in (None, scenario):
                continue
            options = (("checkpoint", snap.checkpoint),) if snap.checkpoint is not None else ()
            specs += [
                EpisodeSpec(scenario, snap.policy, cfg.n_agents, seed, cfg.steps, variant=snap.variant,
                            policy_options=options)
                for seed in cfg.seeds
            ]  # fmt: skip
    return specs + refs


@dataclass(frozen=True)
class Cells:
    """The scores of a budget study, by scenario.

    Attributes:
        curves: ``{scenario: {label: {frames: scores}}}``, scores in seed order.
        references: ``{scenario: {method: scores}}``.
    """

    curves: dict[str, dict[str, dict[int, list[float]]]]
    references: dict[str, dict[str, list[float]]]


def budget_cells(records: Sequence[Mapping[str, Any]]) -> Cells:
    """The final metrics of the records, sorted into curves and reference lines."""
    curves: dict[str, dict[str, dict[int, list[float]]]] = {}
    refs: dict[str, dict[str, list[float]]] = {}
    # In seed order, so that the bootstrap draws the same resamples whatever order the workers finished in.
    for r in sorted(records, key=lambda r: int(r["seed"])):
        point = parse_variant(r.get("variant"))
        if point is None:
            refs.setdefault(r["scenario"], {}).setdefault(method_label(r), []).append(float(r["final"]))
        else:
            by_frames = curves.setdefault(r["scenario"], {}).setdefault(point[0], {})
            by_frames.setdefault(point[1], []).append(float(r["final"]))
    return Cells(curves, refs)


def _interval_text(est: Interval) -> str:
    return f"{est.point:.3f} [{est.low:.3f}, {est.high:.3f}]"


def budget_table(records: Sequence[Mapping[str, Any]]) -> tuple[list[dict], list[dict], list[str]]:
    """Rows per scenario: each snapshot (IQM [95% CI], the references it beats or trails), then each reference.

    ``better``/``worse`` against a reference only where the two intervals are disjoint.
    """
    cells = budget_cells(records)
    md: list[dict] = []
    csv: list[dict] = []
    for scenario in ordered_scenarios(set(cells.curves) | set(cells.references)):
        up = M.higher_is_better(scenario)
        refs = {name: iqm_interval(s) for name, s in cells.references.get(scenario, {}).items()}
        rows: list[tuple[str, int | None, list[float]]] = [
            (name, frames, scores)
            for name, curve in cells.curves.get(scenario, {}).items()
            for frames, scores in sorted(curve.items())
        ]
        rows += [(name, None, scores) for name, scores in cells.references.get(scenario, {}).items()]
        for name, frames, scores in rows:
            est = iqm_interval(scores)
            verdicts = {} if frames is None else {ref: versus(est, r, up) for ref, r in refs.items()}
            better = [ref for ref, v in verdicts.items() if v == "better"]
            worse = [ref for ref, v in verdicts.items() if v == "worse"]
            base = {"Scenario": scenario_label(scenario), "Method": name, "Frames": frames, "Seeds": len(scores)}
            md.append(
                base
                | {
                    "Final IQM [95% CI]": _interval_text(est),
                    "better than": ", ".join(better),
                    "worse than": ", ".join(worse),
                }
            )
            csv.append(
                base
                | {"scenario": scenario, "mean": float(np.mean(scores)), "iqm": est.point}
                | {"iqm_ci_low": est.low, "iqm_ci_high": est.high}
                | {"better_than": ";".join(better), "worse_than": ";".join(worse)}
            )
    columns = ["Scenario", "Method", "Frames", "Seeds", "Final IQM [95% CI]", "better than", "worse than"]
    return md, csv, columns


def budget_figure(records: Sequence[Mapping[str, Any]], path: str | Path) -> Path:
    """One panel per scenario: each curve's IQM and 95% band against training frames, each reference as a line.

    Args:
        records: The budget study's records.
        path: Destination PNG.

    Returns:
        ``path``.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cells = budget_cells(records)
    scenarios = ordered_scenarios(set(cells.curves) | set(cells.references))
    names = list(dict.fromkeys(itertools.chain.from_iterable(cells.curves.get(s, {}) for s in scenarios)))
    refs = list(dict.fromkeys(itertools.chain.from_iterable(cells.references.get(s, {}) for s in scenarios)))
    colours = method_colours(names + refs)
    fig, axes = plt.subplots(1, len(scenarios), figsize=(4.4 * len(scenarios), 3.6), squeeze=False)
    for ax, scenario in zip(axes[0], scenarios, strict=True):
        span: list[float] = []
        for name, curve in cells.curves.get(scenario, {}).items():
            frames = sorted(curve)
            est = [iqm_interval(curve[f]) for f in frames]
            colour = colours[name]
            ax.plot(frames, [e.point for e in est], "o-", color=colour, ms=4, label=f"{name} (IQM, 95% CI)")
            ax.fill_between(frames, [e.low for e in est], [e.high for e in est], color=colour, alpha=0.2, lw=0)
            span += frames
        lo, hi = (min(span), max(span)) if span else (0.0, 1.0)
        for name, scores in cells.references.get(scenario, {}).items():
            line = iqm_interval(scores)
            ax.axhline(line.point, color=colours[name], lw=1.2, ls="--", label=name)
            ax.axhspan(line.low, line.high, color=colours[name], alpha=0.1, lw=0)
        ax.set_xlim(lo - 0.03 * (hi - lo or 1.0), hi + 0.03 * (hi - lo or 1.0))
        ax.set_title(scenario_label(scenario), fontsize=10)
        ax.set_xlabel("training frames", fontsize=9)
        ax.set_ylabel(f"final {metric_axis_label(scenario)}", fontsize=9)
        ax.ticklabel_format(axis="x", style="sci", scilimits=(3, 3))
        ax.tick_params(labelsize=8)
    handles: dict[str, Any] = {}
    for ax in axes[0]:
        for handle, text in zip(*ax.get_legend_handles_labels(), strict=True):
            handles.setdefault(text, handle)
    ncol = min(len(handles), 3 * len(scenarios))
    rows = -(-len(handles) // max(ncol, 1))
    fig.legend(handles.values(), handles.keys(), loc="lower center", ncol=ncol, fontsize=8)
    fig.tight_layout(rect=(0, 0.02 + 0.055 * rows, 1, 1))
    out = Path(path)
    fig.savefig(out, dpi=120)
    plt.close(fig)
    return out


def run_budget(cfg: BudgetConfig, out: Path, argv: Sequence[str], options: RunOptions) -> int:
    """Score every snapshot and reference of ``cfg`` into ``out`` (its lock held); an exit status.

    Writes ``results.jsonl`` (resumable like every study), ``errors.jsonl`` (appended),
    ``table.md``, ``table.csv``, ``budget.png`` and ``study.json`` (``argv``: the command line).
    """
    start = time.perf_counter()
    result = run_sweep(
        budget_plan(cfg),
        ResultStore(out / "results.jsonl"),
        workers=options.workers,
        progress=options.progress,
        desc="budget",
        episode_timeout=options.episode_timeout,
        policy_limits=options.policy_limits,
    )
    errors = ResultStore(out / "errors.jsonl")
    when = time.strftime("%Y-%m-%dT%H:%M:%S%z")
    for failure in result.failures:
        errors.append({**failure.spec.key_fields(), "error": failure.message, "time": when})
        print(f"error: {failure.spec.scenario} {failure.spec.variant or failure.spec.policy}: {failure.message}",
              file=sys.stderr)  # fmt: skip
    if not result.records:
        print("no episodes to tabulate: no table was written", file=sys.stderr)
        return EXIT_NOTHING_WRITTEN
    text = write_study_tables(out, *budget_table(result.records))
    written = ["table.md", "table.csv"]
    if options.figures:
        written.append(budget_figure(result.records, out / "budget.png").name)
    write_manifest(out, "budget", argv, limits=options.policy_limits, wall_s=round(time.perf_counter() - start, 1))
    print(text)
    print(
        f"\n{len(result.records)} episodes ({result.reused} from an earlier run, {len(result.failures)} failed) in "
        f"{time.perf_counter() - start:.1f} s; records in {out}/results.jsonl; wrote {', '.join(written)}"
    )
    return EXIT_FAILED_CELLS if result.failures else EXIT_OK
