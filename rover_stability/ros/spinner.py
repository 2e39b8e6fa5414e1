"""The project's rclpy executor (:func:`create_executor`: the nodes, the benchmark's client), an
executor spun on a background thread (:class:`BackgroundSpinner`: the replay tool, the benchmark),
subscription callbacks that get the MessageInfo under every executor (:class:`WithMessageInfo`)
and the lifecycle nodes' entry point (:func:`run_lifecycle_node`)."""
from __future__ import annotations

import inspect
import threading
from collections.abc import Callable
from typing import Any, Optional

import rclpy
from rclpy.executors import Executor, SingleThreadedExecutor


def create_executor(context: Optional[rclpy.Context] = None, kind: str = "events") -> Executor:
    """The project's executor: for kind "events" rclpy's EventsExecutor (C++ event queue: a
    fraction of the SingleThreadedExecutor's per-callback cost, which rebuilds a wait set in Python
    for every callback) where this rclpy ships it (rclpy.experimental, Jazzy 7.1+), else, and for
    kind "single_threaded", the SingleThreadedExecutor (the node's `executor` parameter)."""
    if kind == "single_threaded":
        return SingleThreadedExecutor(context=context)
    if kind != "events":
        raise ValueError(f"unknown executor kind {kind!r}; use 'events' or 'single_threaded'")
    try:
        from rclpy.experimental import EventsExecutor
    except ImportError:
        return SingleThreadedExecutor(context=context)
    return EventsExecutor(context=context)


class WithMessageInfo:
    """A subscription callback fn(msg, info) that works under both executors of this rclpy.

    rclpy gives a callback the MessageInfo (a dict: publication_sequence_number, source and
    received timestamps) when its signature takes two arguments. The SingleThreadedExecutor then
    calls it with (msg, info); the EventsExecutor of rclpy 7.1 (events_executor.cpp,
    ``callback(msg_info)``) calls it with the one tuple (msg, info), which a plain two-argument
    function cannot take (the executor fails with "SystemError: null argument to internal
    routine"). This object declares the two-argument signature and accepts either call."""

    __signature__ = inspect.Signature([inspect.Parameter("msg", inspect.Parameter.POSITIONAL_ONLY),
                                       inspect.Parameter("info", inspect.Parameter.POSITIONAL_ONLY)])

    def __init__(self, fn: Callable[[Any, Any], None]) -> None:
        self.fn = fn

    def __call__(self, *args: Any) -> None:
        if len(args) == 1:                 # the EventsExecutor: one (msg, info) tuple
            args = args[0]
        self.fn(args[0], args[1])


class BackgroundSpinner:
    """Spin `executor` with spin_once(0.05 s) on a daemon thread until `stop()`.

    An exception raised while spinning ends the thread and is kept in `error`, for the main
    thread to report.
    """

    def __init__(self, executor: Any, name: str) -> None:
        self.executor = executor
        self.error: Optional[BaseException] = None
        self._spinning = True
        self._thread = threading.Thread(target=self._spin, name=name, daemon=True)
        self._thread.start()

    def _spin(self) -> None:
        try:
            while self._spinning:
                self.executor.spin_once(timeout_sec=0.05)
        except BaseException as exc:  # noqa: BLE001 - reported by the main thread
            self.error = exc

    def is_alive(self) -> bool:
        return self._thread.is_alive()

    def stop(self, timeout: float) -> None:
        """Ask the thread to end and wait for it up to `timeout` s."""
        self._spinning = False
        self._thread.join(timeout=timeout)


def run_lifecycle_node(make_node: Callable[[], Any], *, name: str, startup_error: type[Exception],
                       executor_kind: Callable[[Any], str], args: list[str] | None = None) -> int:
    """The console-script entry point of the product's lifecycle nodes (stability_monitor,
    stability_supervisor): rclpy without its signal handlers; `make_node()` (a `startup_error`
    -> its message on stderr, exit 2); configure and activate when the node's `autostart`
    parameter says so (a failed transition: exit 1); spin on `executor_kind(node)`'s executor
    until SIGINT/SIGTERM; then shutdown transition, destroy, rclpy shutdown, exit 0."""
    import signal
    import sys
    from types import FrameType

    from rclpy.executors import ExternalShutdownException
    from rclpy.lifecycle import TransitionCallbackReturn
    from rclpy.signals import SignalHandlerOptions

    argv = sys.argv if args is None else [sys.argv[0], *args]
    rclpy.init(args=argv, signal_handler_options=SignalHandlerOptions.NO)
    stop = False

    def on_signal(signum: int, frame: FrameType | None) -> None:
        del signum, frame
        nonlocal stop
        stop = True

    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
    node: Any = None
    try:
        try:
            node = make_node()
        except startup_error as exc:
            print(f"{name}: {exc}", file=sys.stderr, flush=True)
            return 2
        if node.get_parameter("autostart").value:
            for transition, what in ((node.trigger_configure, "configuration"), (node.trigger_activate, "activation")):
                if transition() != TransitionCallbackReturn.SUCCESS:
                    node.get_logger().error(f"{what} failed")
                    return 1
        executor = create_executor(kind=executor_kind(node))
        node.get_logger().info(f"spinning with {type(executor).__name__}")
        executor.add_node(node)
        while not stop:
            executor.spin_once(timeout_sec=0.05)
        executor.remove_node(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            try:
                node.trigger_shutdown()
            except Exception:  # noqa: BLE001 - best effort at exit
                pass
            node.destroy_node()
        rclpy.try_shutdown()
    return 0
