"""How every node process of the project starts, spins and stops.

One implementation of the Jazzy ``main`` idiom for the three node modules:
``rclpy.init``, build the node, spin, return 0 on Ctrl-C / SIGTERM
(``KeyboardInterrupt``, ``ExternalShutdownException``), 1 when the node
refuses to start (a bad map or parameter: one logged line, no traceback),
and always destroy the node and ``rclpy.try_shutdown()``.
"""

from __future__ import annotations

from collections.abc import Callable

import rclpy
import rclpy.logging
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.exceptions import ParameterException, ParameterUninitializedException
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.impl.implementation_singleton import rclpy_implementation as _impl

__all__ = ["EXECUTORS", "make_executor", "spin", "run_node", "param_descriptor", "param_value"]

EXECUTORS = ("events", "single")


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
        from rclpy.experimental import EventsExecutor

        return EventsExecutor(context=context)
    if kind == "single":
        return SingleThreadedExecutor(context=context)
    raise ValueError(f"unknown executor {kind!r}; choose one of {', '.join(EXECUTORS)}")


def spin(executor, context=None) -> None:
    """Spin until the context shuts down.

    ``EventsExecutor.spin()`` in the Jazzy PyPI wheels never fires timers
    (measured: a 50 Hz steady timer did not run once in 5 s), while its
    ``spin_once`` does, so every executor is spun by ``spin_once`` calls.
    A publish that fails because a signal shut the context down mid-callback
    ends the loop quietly (found by tests/ros/test_bringup_loop.py).
    """
    while rclpy.ok(context=context):
        try:
            executor.spin_once(timeout_sec=0.1)
        except _impl.RCLError:
            # SIGINT/SIGTERM shut the context down while a callback was publishing
            # ("publisher's context is invalid"): that is a normal shutdown, not a crash
            if rclpy.ok(context=context):
                raise


def run_node(argv: list[str], factory: Callable[[], object], *, logger_name: str,
             refuse: tuple[type[BaseException], ...] = (), logged: tuple[type[BaseException], ...] = (),
             executor: str = "events", describe: Callable[[BaseException], str] | None = None) -> int:
    """Run one node until Ctrl-C or SIGTERM; returns the process exit code.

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
    # rclpy.init installs its SIGINT and SIGTERM handlers (Jazzy's default
    # SignalHandlerOptions.ALL): both shut the context down and end spin()
    rclpy.init(args=argv)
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
        spin(ex)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except _impl.RCLError:
        # a signal shut the context down between two waits: a normal shutdown
        if rclpy.ok():
            raise
    finally:
        if ex is not None:
            # bounded: an unbounded wait for in-flight callbacks could keep a
            # node from exiting after SIGTERM (one planner needed SIGKILL in a
            # 50-round bring-up loop)
            ex.shutdown(timeout_sec=1.0)
        if node is not None:
            close = getattr(node, "close", None)
            if callable(close):
                close()
            node.destroy_node()
        rclpy.try_shutdown()
    return 0
