"""Trained re-ID weights shipped with the package.

``bdb_attention_light.pt`` (half precision, ID classifiers removed) was trained by
``surround-reid train-reid --drop attention --backbone light`` on the benchmark's train
split; ``bdb_attention_light.config.json`` and ``bdb_attention_light.train_log.jsonl``
beside it are that run's configuration (command, commit, machine) and log.
"""

from __future__ import annotations

from pathlib import Path

SHIPPED = Path(__file__).with_name("bdb_attention_light.pt")
