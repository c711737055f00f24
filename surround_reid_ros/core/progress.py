"""Progress bars for long work (tqdm, on stderr): shown on a terminal, gone with ``--quiet``
(``enabled`` False), in CI (the CI variable set) and where stderr is not a terminal (a log file keeps
the commands' own result lines instead of a bar's redraws)."""

from __future__ import annotations

import os
import sys

from tqdm import tqdm


def shown(enabled: bool = True) -> bool:
    return enabled and not os.environ.get("CI") and sys.stderr.isatty()


def progress_bar(total: float | None, desc: str, enabled: bool = True, unit: str = "it") -> tqdm:
    """A bar of ``total`` steps (None: a counter), left off the terminal when done."""
    return tqdm(total=total, desc=desc, unit=unit, disable=not shown(enabled), leave=False, file=sys.stderr,
                dynamic_ncols=True)
