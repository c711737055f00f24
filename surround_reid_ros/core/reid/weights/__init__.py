"""Trained re-ID weights shipped with the package.

``bdb_attention_light.pt`` (half precision, ID classifiers removed) was trained by
``surround-reid train-reid --drop attention --backbone light`` (seed 0, 4,500 steps) on the
benchmark's train split as generated now: the fusion node's features. ``bdb_batch_light.pt`` is
plain BDB (fixed Batch DropBlock mask), trained the same way with ``--drop batch``: the features
of Table 3's Baseline row. The ``.config.json`` and ``.train_log.jsonl`` beside each are that
run's configuration (command, commit, machine) and log. Seed 0 is train-reid's default; no seed
was chosen by its score (docs/reid.md).
"""

from __future__ import annotations

from pathlib import Path

SHIPPED = Path(__file__).with_name("bdb_attention_light.pt")
BASELINE = Path(__file__).with_name("bdb_batch_light.pt")
