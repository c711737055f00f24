"""Memory of processes and of blocks of work, for the benchmarks.

Resident memory is read from Linux's ``/proc/PID/status`` (``VmRSS`` now, ``VmHWM`` its peak).
The peak is reset by writing 5 to ``/proc/PID/clear_refs``, so a block's peak can be measured
inside a long process (``PeakMemory``); before a reset, freed heap memory goes back to the
system (``malloc_trim``), or a block would reuse pages still counted as resident and read as
costing nothing. On CUDA a block's peak is torch's ``max_memory_allocated``. Where ``/proc``
is missing (not Linux) every reading is None and the benchmarks print "n/a".
"""

from __future__ import annotations

import ctypes
import ctypes.util
import gc
from dataclasses import dataclass
from functools import cache
from pathlib import Path

MIB = 1 << 20


@dataclass(frozen=True)
class ProcessMemory:
    rss: int  # bytes resident now
    peak: int  # bytes resident at most, since start or the last reset_peak


def process_memory(pid: int | str = "self") -> ProcessMemory | None:
    """The process's resident memory, or None when it has ended or /proc cannot tell."""
    try:
        text = Path(f"/proc/{pid}/status").read_text()
    except OSError:
        return None
    values = {}
    for line in text.splitlines():
        key, _, rest = line.partition(":")
        if key in ("VmRSS", "VmHWM"):
            values[key] = int(rest.split()[0]) * 1024  # kB
    if len(values) < 2:  # a zombie has no memory lines
        return None
    return ProcessMemory(values["VmRSS"], values["VmHWM"])


def reset_peak(pid: int | str = "self") -> bool:
    """Start the process's peak again from its resident memory now; False where Linux cannot."""
    try:
        Path(f"/proc/{pid}/clear_refs").write_text("5")
    except OSError:
        return False
    return True


@cache
def _malloc_trim():
    name = ctypes.util.find_library("c")
    try:
        return ctypes.CDLL(name).malloc_trim if name else None
    except (OSError, AttributeError):  # not glibc
        return None


def release_free_memory() -> None:
    """Collect garbage and hand the heap's free pages back to the system (glibc only)."""
    gc.collect()
    trim = _malloc_trim()
    if trim is not None:
        trim(0)


def process_tree(pid: int) -> list[int]:
    """``pid`` and every live descendant (children from /proc/PID/task/*/children), parents first."""
    out, todo = [], [pid]
    while todo:
        p = todo.pop(0)
        out.append(p)
        for children in Path(f"/proc/{p}/task").glob("*/children"):
            try:
                todo += [int(c) for c in children.read_text().split()]
            except OSError:  # the thread or process ended meanwhile
                continue
    return out


def process_name(pid: int) -> str:
    """What a process of the graph is: the ``--name`` of a node process, else its command's
    first words."""
    try:
        argv = Path(f"/proc/{pid}/cmdline").read_bytes().decode(errors="replace").split("\0")
    except OSError:
        return str(pid)
    if "--name" in argv[:-1]:
        return argv[argv.index("--name") + 1]
    return " ".join(a.rsplit("/", 1)[-1] for a in argv[:4] if a)


def resident_bytes(device: str = "cpu") -> int | None:
    """Bytes held now: this process's resident memory (after handing free heap pages back), or
    what torch has allocated on a CUDA device; None where it cannot be read."""
    if str(device).startswith("cuda"):
        import torch

        torch.cuda.synchronize(device)
        return torch.cuda.memory_allocated(device)
    release_free_memory()
    now = process_memory()
    return None if now is None else now.rss


class PeakMemory:
    """The peak memory a block of work adds, in bytes (``with PeakMemory(device) as m: ...``, then
    ``m.increase``): resident memory of this process on the CPU, torch's allocations on CUDA;
    None where it cannot be measured."""

    def __init__(self, device: str = "cpu") -> None:
        self.cuda = str(device).startswith("cuda")
        self.device = device
        self.increase: int | None = None
        self._base: int | None = None

    def __enter__(self) -> PeakMemory:
        self._base = resident_bytes(self.device)
        if self.cuda:
            import torch

            torch.cuda.reset_peak_memory_stats(self.device)
        elif not reset_peak():
            self._base = None
        return self

    def __exit__(self, *exc: object) -> None:
        if self._base is None:
            return
        if self.cuda:
            import torch

            torch.cuda.synchronize(self.device)
            self.increase = torch.cuda.max_memory_allocated(self.device) - self._base
            return
        now = process_memory()
        self.increase = None if now is None else max(0, now.peak - self._base)


def mib(value: int | None, digits: int = 0) -> str:
    """Bytes as MiB for a table, "n/a" when not measured."""
    return "n/a" if value is None else f"{value / MIB:.{digits}f}"
