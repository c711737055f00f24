"""rclpy start-up and shutdown shared by every command: signals, context, stop flag.

rclpy's own SIGINT handler shuts the context down from under running code; the
commands here install theirs instead, so that Ctrl-C and SIGTERM end work at a
point where bags can be closed and nodes destroyed cleanly.
"""

from __future__ import annotations

import signal
import threading
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from types import FrameType

import rclpy
import rclpy.node
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.signals import SignalHandlerOptions

from surround_reid_ros.core.errors import UserError


class StopFlag:
    """Set by SIGINT / SIGTERM (or by code); polled by loops that must end cleanly."""

    def __init__(self) -> None:
        self._event = threading.Event()
        self.signal: int | None = None

    def set(self, signum: int | None = None) -> None:
        if self.signal is None:
            self.signal = signum
        self._event.set()

    def is_set(self) -> bool:
        return self._event.is_set()

    def wait(self, timeout: float) -> bool:
        return self._event.wait(timeout)

    def install(self) -> None:
        """Route SIGINT and SIGTERM to this flag (main thread only)."""

        def handler(signum: int, _frame: FrameType | None) -> None:
            self.set(signum)

        signal.signal(signal.SIGINT, handler)
        signal.signal(signal.SIGTERM, handler)


@contextmanager
def ros_context(args: Sequence[str] | None = None) -> Iterator[None]:
    """rclpy.init without rclpy's signal handlers; always shuts down. ROS arguments that rcl
    refuses (an unknown one, a params file it cannot parse) are a one-line UserError."""
    try:
        rclpy.init(args=list(args) if args is not None else None, signal_handler_options=SignalHandlerOptions.NO)
    except (_rclpy.RCLError, _rclpy.UnknownROSArgsError) as exc:  # RCLInvalidROSArgsError is an RCLError
        text = " ".join(str(exc).split())
        if isinstance(exc, _rclpy.UnknownROSArgsError):
            raise UserError(f"unknown ROS arguments {text} (in {' '.join(args or [])!r})") from None
        raise UserError(f"ROS arguments {' '.join(args or [])!r} refused: {text[:300]}") from None
    try:
        yield
    finally:
        if rclpy.ok():
            rclpy.shutdown()


@contextmanager
def spinning(node: rclpy.node.Node, period_s: float = 0.02) -> Iterator[None]:
    """Spin ``node`` on an executor of its own in a background thread for the with-block (a probe
    whose callbacks must run while the calling thread replays or waits)."""
    from rclpy.executors import SingleThreadedExecutor

    executor = SingleThreadedExecutor()
    executor.add_node(node)
    done = threading.Event()

    def spin() -> None:
        while not done.is_set():
            executor.spin_once(timeout_sec=period_s)

    spinner = threading.Thread(target=spin, daemon=True)
    spinner.start()
    try:
        yield
    finally:
        done.set()
        spinner.join(timeout=2.0)
        executor.remove_node(node)
        executor.shutdown()
