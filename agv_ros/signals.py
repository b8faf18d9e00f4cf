"""Stop signals of a node process (standard library only).

A node process stops on SIGINT (Ctrl-C) or SIGTERM (``agv-fleet up``, the
demo and the tests stop their nodes so). rclpy's own handlers shut the
context down from the signal, at any moment, also while a callback is
publishing; the EventsExecutor then logs that callback's "publisher's
context is invalid" as FATAL with a stack trace. The handlers here only
record the request: :func:`agv_ros.runtime.run_node` ends its spin loop
between two callbacks and shuts the executor, the node and the context
down in that order, exit code 0.

A signal can also come while the process is still importing rclpy (a
second or so after it starts): a node module run as a program installs
the handlers on its first line (:func:`install_early`), before it imports
anything heavy, and :func:`agv_ros.runtime.run_node` then returns 0 at
once without starting the node.
"""

from __future__ import annotations

import signal

__all__ = ["StopSignals", "early", "install_early"]


class StopSignals:
    """SIGINT and SIGTERM handlers that only record the request to stop.

    Use as a context manager around the node's life (the previous handlers
    come back on exit); :attr:`received` names the first signal.
    """

    SIGNALS = (signal.SIGINT, signal.SIGTERM)

    def __init__(self) -> None:
        self.received: str | None = None
        self._old: dict[int, object] = {}
        self._depth = 0

    def _handler(self, signum: int, _frame) -> None:
        if self.received is None:
            self.received = signal.Signals(signum).name

    def requested(self) -> bool:
        """A stop signal has come."""
        return self.received is not None

    def __enter__(self) -> StopSignals:
        if self._depth == 0:
            for sig in self.SIGNALS:
                self._old[sig] = signal.signal(sig, self._handler)
        self._depth += 1
        return self

    def __exit__(self, *exc) -> None:
        self._depth -= 1
        if self._depth == 0:
            for sig, old in self._old.items():
                signal.signal(sig, old)


_EARLY: StopSignals | None = None


def install_early() -> StopSignals:
    """Install the process's stop handlers now (first line of a node
    program); later calls, and :func:`early`, return the same instance."""
    global _EARLY
    if _EARLY is None:
        _EARLY = StopSignals().__enter__()
    return _EARLY


def early() -> StopSignals | None:
    """The handlers :func:`install_early` installed, if it was called."""
    return _EARLY
