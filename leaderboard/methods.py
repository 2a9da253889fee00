"""The methods the leaderboard knows by name, and what each needs: one entry per method.

What sets a method apart is a property of its :class:`Method` entry in :data:`METHODS`, never
a comparison of its name elsewhere:

- ``label``: how the paper and the tables name it (``SPIN``, ``CBBA-local``);
- ``couplings``: it runs in several coupling modes, one table row each, and takes the
  ``mapper`` option (SPIN);
- ``checkpoint_package``: it is a learned policy that loads a checkpoint, shipped as
  ``<package>/checkpoints/<scenario>.pt`` (MAPPO); a cell without one cannot run, and a
  record's fingerprint includes the checkpoint's bytes;
- ``validated_sizes``: ``"module:attribute"`` of a torch-free mapping ``scenario -> (low, high)``
  of the swarm sizes its shipped checkpoints were validated on; outside them a cell runs with
  a note.

A new learned method, or a new SPIN variant, is one entry here. A name without an entry (a
third-party ``module:factory``, or a built-in policy with nothing special) gets
:func:`method_entry`'s plain default. Nothing here imports torch: packages are looked up, not loaded.
"""

from __future__ import annotations

import importlib
import importlib.util
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

__all__ = ["METHODS", "TRAINER_METHOD", "Method", "method_entry", "policy_rows"]

#: The variant of a learned method's rows scored with the checkpoints of another folder.
CHECKPOINTS_VARIANT = "checkpoints="


@dataclass(frozen=True)
class Method:
    """A method known by name and what it needs (see the module doc).

    Attributes:
        name: The built-in name (a key of ``spin_policies.POLICIES``) or ``module:factory``.
        label: The name in tables and figures.
        couplings: Whether it runs one row per coupling mode and takes the ``mapper`` option.
        checkpoint_package: The package whose ``checkpoints/<scenario>.pt`` it loads; ``None``:
            it needs no checkpoint.
        validated_sizes: ``"module:attribute"`` of the swarm sizes its shipped checkpoints were
            validated on, per scenario (``None``: no range is vouched for or checked).
    """

    name: str
    label: str
    couplings: bool = False
    checkpoint_package: str | None = None
    validated_sizes: str | None = None

    @property
    def needs_checkpoint(self) -> bool:
        """Whether it is a learned policy that loads a checkpoint."""
        return self.checkpoint_package is not None

    def rows(self, couplings: Sequence[str], mapper: str) -> list[dict[str, Any]]:
        """Its rows in a study: one per coupling mode where it has couplings, else one."""
        if not self.couplings:
            return [{"policy": self.name, "coupling": None, "variant": None, "policy_options": ()}]
        variant = None if mapper == "paper" else f"mapper={mapper}"
        options = (("mapper", mapper),) if mapper != "paper" else ()
        return [
            {
                "policy": self.name,
                "coupling": c,
                "variant": variant,
                "policy_options": tuple(sorted((("coupling", c),) + options)),
            }
            for c in couplings
        ]

    def checkpoint_folder_row(self, scenario: str, folder: str) -> tuple[str, tuple[tuple[str, Any], ...]]:
        """The ``(variant, policy_options)`` of a row scored with ``folder/<scenario>.pt`` instead of the shipped one."""
        return f"{CHECKPOINTS_VARIANT}{folder}", (("checkpoint", str(Path(folder) / f"{scenario}.pt")),)

    def paper_comparable(self, variant: str | None) -> bool:
        """Whether a row of this variant stands beside the paper's: the default, or a learned method's own checkpoints."""
        return variant is None or (self.needs_checkpoint and variant.startswith(CHECKPOINTS_VARIANT))

    def checkpoint_path(self, scenario: str, options: Mapping[str, Any]) -> str | None:
        """The checkpoint file it would load for ``scenario`` (``options['checkpoint']`` or the shipped one)."""
        if options.get("checkpoint"):
            return str(options["checkpoint"])
        if self.checkpoint_package is None:
            return None
        spec = importlib.util.find_spec(self.checkpoint_package)
        if spec is None or not spec.submodule_search_locations:
            return None
        return str(Path(next(iter(spec.submodule_search_locations))) / "checkpoints" / f"{scenario}.pt")

    def missing_checkpoint(self, scenario: str) -> str | None:
        """Why no shipped checkpoint can serve ``scenario`` (``None``: one is there), without importing torch.

        The shipped policies run at any ``N`` (their parameters do not depend on it); outside the
        swarm sizes they were validated on they still run, with :meth:`range_note`.
        """
        package = self.checkpoint_package
        if package is None:
            return None
        if importlib.util.find_spec(package) is None:
            return f"{package} is not installed"
        path = resources.files(package) / "checkpoints" / f"{scenario}.pt"
        if not path.is_file():
            return f"no shipped checkpoint {package}/checkpoints/<scenario>.pt (train one with spin-mappo-train)"
        return None

    def range_note(self, scenario: str, n_agents: int) -> str | None:
        """A note when its shipped checkpoint runs outside the swarm sizes it was validated on."""
        if self.validated_sizes is None:
            return None
        module, _, attribute = self.validated_sizes.partition(":")
        if importlib.util.find_spec(module.partition(".")[0]) is None:
            return None
        sizes: Mapping[str, tuple[int, int]] = getattr(importlib.import_module(module), attribute)
        low, high = sizes.get(scenario, (10, 10))
        if low <= n_agents <= high:
            return None
        return (
            f"the shipped checkpoint is validated on N = {low} … {high}, so its cells outside that range are "
            "unvouched for"
        )


#: Every built-in method with its label; :func:`method_entry` answers for the others.
METHODS: dict[str, Method] = {
    m.name: m
    for m in (
        Method("spin", "SPIN", couplings=True),
        Method("apf", "APF"),
        Method("cbba", "CBBA"),
        Method("cbba_local", "CBBA-local"),
        Method("lloyd", "Lloyd"),
        Method("random", "Random"),
        Method(
            "mappo",
            "MAPPO",
            checkpoint_package="mappo_training",
            validated_sizes="mappo_training.config:SHIPPED_VALIDATED_N",
        ),
    )
}
#: The method that scores the policy checkpoints ``spin-mappo-train`` writes (``budget --runs``).
TRAINER_METHOD = "mappo"


def method_entry(name: str) -> Method:
    """The entry of ``name``, or a plain one (its name as label, nothing needed) for a name without an entry."""
    return METHODS.get(name) or Method(name, name)


def policy_rows(names: Sequence[str], couplings: Sequence[str], mapper: str) -> list[dict[str, Any]]:
    """The rows of a study's methods, in order, each name once (:meth:`Method.rows`)."""
    return [row for name in dict.fromkeys(names) for row in method_entry(name).rows(couplings, mapper)]
