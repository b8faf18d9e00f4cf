"""How every node process of the project starts, spins and stops.

One implementation of the Jazzy ``main`` idiom for the three node modules
(:func:`run_node`): ``rclpy.init``, build the node, spin, return 0 on Ctrl-C /
SIGTERM, 1 when the node refuses to start (a bad map or parameter: one
logged line, no traceback), the node's ``exit_code`` when it sets one
(:data:`EXIT_RETRY`: it gave up waiting for its inputs), and always
destroy the node and ``rclpy.try_shutdown()``.

Signals: :func:`run_node` uses the handlers of :mod:`agv_ros.signals`
instead of rclpy's, so a stop never interrupts a callback (no FATAL, no
traceback, exit 0). Before ``rclpy.init`` it guards the shared-memory ports
a killed process left deaf (:mod:`agv_ros.shm_ports`).

Its two parts are used by every other process that spins (several nodes in
one process, the benches): :func:`spin`, the one spin loop (optionally until
a stop predicate holds), and :func:`shutdown_executor`, the one bounded
shutdown (executor first, at most 1 s for in-flight callbacks, then the
nodes).
"""

from __future__ import annotations

import contextlib
from collections.abc import Callable, Iterable, Iterator

import rclpy
import rclpy.logging
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.exceptions import ParameterException, ParameterUninitializedException
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.impl.implementation_singleton import rclpy_implementation as _impl
from rclpy.signals import SignalHandlerOptions

from agv_ros.shm_ports import guard_zombie_ports
from agv_ros.signals import STOP_LIMIT_S, StopSignals, early

__all__ = ["EXECUTORS", "SHUTDOWN_TIMEOUT_S", "make_executor", "spin", "shutdown_executor", "ros_process", "run_node",
           "param_descriptor", "param_value"]

EXECUTORS = ("events", "single")

#: Seconds :func:`shutdown_executor` waits for in-flight callbacks.
SHUTDOWN_TIMEOUT_S = 1.0


def param_descriptor(text: str, *, read_only: bool = False, fmin: float | None = None,
                     fmax: float | None = None, imin: int | None = None, imax: int | None = None,
                     ptype: int | None = None) -> ParameterDescriptor:
    """A ParameterDescriptor with a description and, optionally, a float or
    integer range (inclusive) and a type; ``read_only`` parameters can only
    be set at start-up (``--params-file``, ``-p``)."""
    d = ParameterDescriptor(description=text, read_only=read_only)
    if ptype is not None:
        d.type = ptype
    if fmin is not None:
        d.floating_point_range = [FloatingPointRange(from_value=float(fmin), to_value=float(fmax), step=0.0)]
    if imin is not None:
        d.integer_range = [IntegerRange(from_value=int(imin), to_value=int(imax), step=0)]
    return d


def param_value(node, name: str):
    """A declared parameter's value, or None when it has no value yet (a
    required array parameter that was not given)."""
    try:
        return node.get_parameter(name).value
    except ParameterUninitializedException:
        return None


def make_executor(kind: str, context=None):
    """An executor by name: ``"events"`` (rclpy.experimental.EventsExecutor)
    or ``"single"`` (SingleThreadedExecutor)."""
    if kind == "events":
        import sys

        from rclpy.experimental import EventsExecutor

        try:
            sys.stderr.fileno()
        except (AttributeError, OSError, ValueError):
            # EventsExecutor calls faulthandler.enable() on sys.stderr, which needs a file
            # descriptor: not so under a capturing test runner or an embedding program
            saved, sys.stderr = sys.stderr, sys.__stderr__
            try:
                return EventsExecutor(context=context)
            finally:
                sys.stderr = saved
        return EventsExecutor(context=context)
    if kind == "single":
        return SingleThreadedExecutor(context=context)
    raise ValueError(f"unknown executor {kind!r}; choose one of {', '.join(EXECUTORS)}")


def spin(executor, context=None, stop: Callable[[], bool] | None = None, timeout_sec: float = 0.1,
         between: Callable[[], float] | None = None) -> None:
    """Spin ``executor`` until ``context`` shuts down or ``stop()`` is true.

    ``EventsExecutor.spin()`` in the Jazzy PyPI wheels never fires timers
    (measured: a 50 Hz steady timer did not run once in 5 s), while its
    ``spin_once`` does, so every executor is spun by ``spin_once`` calls.
    A publish that fails because a signal shut the context down mid-callback
    ends the loop quietly (found by tests/ros/test_bringup_loop.py).

    Parameters
    ----------
    executor : rclpy.executors.Executor
        The executor (its nodes already added).
    context : rclpy.context.Context, optional
        The context whose shutdown ends the loop (default: the global one).
    stop : callable, optional
        Checked before every ``spin_once``; True ends the loop (an exception
        it raises propagates). Default: spin until shutdown.
    timeout_sec : float
        Longest wait of one ``spin_once`` (how late ``stop`` may be noticed
        when nothing happens).
    between : callable, optional
        Called after every ``spin_once``; returns the longest wait of the
        next one (:meth:`agv_ros.formation_node.AnswerBatch.after_spin`).
    """
    wait = timeout_sec
    while rclpy.ok(context=context) and not (stop is not None and stop()):
        try:
            executor.spin_once(timeout_sec=wait)
            if between is not None:
                wait = between()
        except _impl.RCLError:
            # SIGINT/SIGTERM shut the context down while a callback was publishing
            # ("publisher's context is invalid"): that is a normal shutdown, not a crash
            if rclpy.ok(context=context):
                raise


def shutdown_executor(executor, nodes: Iterable[object] = (), timeout_sec: float = SHUTDOWN_TIMEOUT_S) -> None:
    """Shut ``executor`` down (bounded), then close and destroy ``nodes``.

    The wait for in-flight callbacks is bounded: an unbounded one could keep
    a node from exiting after SIGTERM (one planner needed SIGKILL in a
    50-round bring-up loop). Then, in order, every node's ``close()`` (when
    it has one, e.g. the planner's worker thread) and ``destroy_node()``;
    the nodes are destroyed even when the executor's shutdown raises.

    Parameters
    ----------
    executor : rclpy.executors.Executor or None
        The executor (None: nothing to shut down, e.g. it was never made).
    nodes : iterable of rclpy.node.Node
        Nodes to destroy (None entries are skipped).
    timeout_sec : float
        Longest wait for in-flight callbacks (default 1 s).
    """
    nodes = [n for n in nodes if n is not None]
    try:
        if executor is not None:
            executor.shutdown(timeout_sec=timeout_sec)
    finally:
        for node in nodes:
            if executor is not None:
                # unregister the node's callbacks first: the EventsExecutor aborts the
                # process ("Destroying callback manager with callbacks remaining") when it
                # is freed while a destroyed node's subscriptions are still registered
                try:
                    executor.remove_node(node)
                except Exception:  # noqa: BLE001 -- best effort on the way out
                    pass
            close = getattr(node, "close", None)
            if callable(close):
                close()
            node.destroy_node()


#: Exit code of a node that gave up waiting for its inputs (sysexits' EX_TEMPFAIL: start it again).
EXIT_RETRY = 75


@contextlib.contextmanager
def ros_process(argv: list[str], *, label: str, logger_name: str) -> Iterator[StopSignals | None]:
    """The start and end of a node process's ROS side, around its loop.

    Our stop handlers, not rclpy's (:mod:`agv_ros.signals`: a signal asks
    the loop to stop between callbacks; installed until the context is shut
    down); off the shared-memory ports a killed process left deaf
    (:func:`agv_ros.shm_ports.guard_zombie_ports`, before the participant,
    logged to ``logger_name``); ``rclpy.init`` with ``argv``; ``rclpy``
    shut down at the end, whatever happens.

    Yields
    ------
    StopSignals or None
        The stop handlers (``requested()``: the loop should end), or None
        when a stop came while the program was still importing (then rclpy
        is not initialised).
    """
    with early() or StopSignals(STOP_LIMIT_S, label=label) as stop, guard_zombie_ports() as ports:
        if stop.requested():
            yield None
            return
        rclpy.init(args=argv, signal_handler_options=SignalHandlerOptions.NO)
        try:
            if ports.ports:
                rclpy.logging.get_logger(logger_name).info(ports.describe())
            yield stop
        finally:
            rclpy.try_shutdown()


def run_node(argv: list[str], factory: Callable[[], object], *, logger_name: str,
             refuse: tuple[type[BaseException], ...] = (), logged: tuple[type[BaseException], ...] = (),
             executor: str = "events", describe: Callable[[BaseException], str] | None = None) -> int:
    """Run one node until Ctrl-C or SIGTERM, or until the node sets an
    ``exit_code`` attribute other than None; returns the process exit code.

    Parameters
    ----------
    argv : list of str
        The process arguments (ROS arguments included).
    factory : callable
        Builds the node (after ``rclpy.init``).
    logger_name : str
        Logger for a refusal message.
    refuse : tuple of exception types
        Errors of the factory that mean "refuse to start": logged as
        ``refusing to start: ...`` and exit 1. A parameter of the wrong type
        (``ParameterException``) always is.
    logged : tuple of exception types
        Refusals the node has already logged itself: exit 1 silently.
    executor : str
        One of :data:`EXECUTORS`.
    describe : callable, optional
        Text of a refusal (default ``str(exc)``).
    """
    with ros_process(argv, label=logger_name, logger_name=logger_name) as stop:
        if stop is None:  # stopped while the program was still importing
            return 0
        node = None
        ex = None
        try:
            try:
                node = factory()
            except logged:
                return 1
            except (*refuse, ParameterException) as exc:
                text = describe(exc) if describe else str(exc)
                rclpy.logging.get_logger(logger_name).fatal(f"refusing to start: {text}")
                return 1
            ex = make_executor(executor)
            ex.add_node(node)
            spin(ex, stop=lambda: stop.requested() or getattr(node, "exit_code", None) is not None)
        except (KeyboardInterrupt, ExternalShutdownException):
            pass
        finally:
            # after a stop signal the whole stop, teardown included, is bounded by
            # agv_ros.signals.STOP_LIMIT_S (a deadline armed by the signal itself)
            if stop.requested():
                # the teardown order of rclpy's own handlers (context first, then the
                # executor and the node), now at a moment no callback runs
                rclpy.try_shutdown()
            shutdown_executor(ex, [node])
    return getattr(node, "exit_code", None) or 0
