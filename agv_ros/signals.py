"""Stop signals of a node process (standard library only).

A node process stops on SIGINT (Ctrl-C) or SIGTERM (``agv-fleet up``, the
demo and the tests stop their nodes so). rclpy's own handlers shut the
context down from the signal, at any moment, also while a callback is
publishing; the EventsExecutor then logs that callback's "publisher's
context is invalid" as FATAL with a stack trace. The handlers here only
record the request: :func:`agv_ros.runtime.run_node` ends its spin loop
between two callbacks and shuts the context, the executor and the node
down, exit code 0.

A signal can also come while the process is still importing rclpy (a
second or so after it starts): a node module run as a program installs
the handlers on its first line (:func:`install_early`), before it imports
anything heavy, and :func:`agv_ros.runtime.run_node` then returns 0 at
once without starting the node.

The stop is also bounded in time, whatever the main thread is doing. A
Python signal handler runs only when the main thread next executes Python
code, so a main thread stuck inside a C call (a DDS participant being
created, a wait, a teardown) would never see the request. The C-level
handler writes the signal's number to a wake-up socket
(:func:`signal.set_wakeup_fd`) at once; a watcher thread reads it, records
the request and arms a deadline: a process still alive
:data:`STOP_LIMIT_S` after the first signal writes one line to stderr and
ends with exit code 0 (it was asked to stop). The limit is below the 5 s
grace after which ``agv-fleet up`` and the tests SIGKILL a node.
"""

from __future__ import annotations

import os
import signal
import socket
import sys
import threading

__all__ = ["STOP_LIMIT_S", "StopSignals", "early", "install_early"]

#: Longest time from the first stop signal to the end of the process; past it
#: the process exits without finishing its teardown (logged on stderr).
STOP_LIMIT_S = 4.0


class StopSignals:
    """SIGINT and SIGTERM handlers that only record the request to stop.

    Use as a context manager around the node's life (the previous handlers
    come back on exit); :attr:`received` names the first signal.

    Parameters
    ----------
    limit_s : float or None
        Deadline from the first signal to a forced exit (see the module
        text; node programs use :data:`STOP_LIMIT_S`); None (default) arms
        none: a tool whose stop takes long on purpose (the demo writes its
        pictures after Ctrl-C) or a process that must not be ended (a test
        runner).
    label : str
        Names the process in the forced exit's stderr line.
    """

    SIGNALS = (signal.SIGINT, signal.SIGTERM)

    def __init__(self, limit_s: float | None = None, label: str = "node") -> None:
        if limit_s is not None and not limit_s > 0:
            raise ValueError(f"limit_s must be > 0 or None, got {limit_s!r}")
        self.received: str | None = None
        self.limit_s = limit_s
        self.label = label
        self._old: dict[int, object] = {}
        self._old_wakeup: int | None = None
        self._sockets: tuple[socket.socket, socket.socket] | None = None
        self._deadline: threading.Timer | None = None
        self._depth = 0

    def _record(self, signum: int) -> None:
        if self.received is None:
            self.received = signal.Signals(signum).name
        if self.limit_s is not None and self._deadline is None:
            self._deadline = threading.Timer(self.limit_s, self._give_up)
            self._deadline.daemon = True
            self._deadline.start()

    def _handler(self, signum: int, _frame) -> None:
        self._record(signum)

    def _give_up(self) -> None:
        sys.stderr.write(f"[{self.label}] still running {self.limit_s:g} s after {self.received}; "
                         "exiting without finishing the teardown\n")
        sys.stderr.flush()
        os._exit(0)

    def _watch(self, reader: socket.socket) -> None:
        # woken by the C-level handler even while the main thread is stuck in C
        while True:
            try:
                data = reader.recv(16)
            except OSError:
                return
            if not data:
                return
            for signum in data:
                if signum in self.SIGNALS:
                    self._record(signum)

    def requested(self) -> bool:
        """A stop signal has come."""
        return self.received is not None

    def __enter__(self) -> StopSignals:
        if self._depth == 0:
            for sig in self.SIGNALS:
                self._old[sig] = signal.signal(sig, self._handler)
            if self.limit_s is not None:
                reader, writer = socket.socketpair()
                writer.setblocking(False)
                self._sockets = (reader, writer)
                self._old_wakeup = signal.set_wakeup_fd(writer.fileno(), warn_on_full_buffer=False)
                threading.Thread(target=self._watch, args=(reader,), name="stop-signal-watcher",
                                 daemon=True).start()
        self._depth += 1
        return self

    def __exit__(self, *exc) -> None:
        self._depth -= 1
        if self._depth == 0:
            for sig, old in self._old.items():
                signal.signal(sig, old)
            if self._sockets is not None:
                signal.set_wakeup_fd(self._old_wakeup if self._old_wakeup is not None else -1)
                # the watcher ends on the closed pair; a deadline already armed
                # stays armed (the process is on its way out)
                for s in self._sockets:
                    s.close()
                self._sockets = None


_EARLY: StopSignals | None = None


def install_early(label: str | None = None) -> StopSignals:
    """Install the process's stop handlers now (first line of a node
    program); later calls, and :func:`early`, return the same instance.

    ``label`` (default: the program's name) names the process in the
    forced exit's stderr line."""
    global _EARLY
    if _EARLY is None:
        _EARLY = StopSignals(STOP_LIMIT_S, label=label or os.path.basename(sys.argv[0] or "node")).__enter__()
    return _EARLY


def early() -> StopSignals | None:
    """The handlers :func:`install_early` installed, if it was called."""
    return _EARLY
