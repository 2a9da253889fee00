"""``python -m mappo_training``: the ``spin-mappo-train`` CLI."""

from mappo_training.cli import main

raise SystemExit(main())
