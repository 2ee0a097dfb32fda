"""The body of every heeltoe node executable's ``main``: init, spin, stop cleanly; and
``background_node``, the same for a client that spins its node in a thread of its own.

Jazzy's ``rclpy.init()`` is no context manager, so: init, build the node, spin until
Ctrl-C (SIGINT) or SIGTERM (``ExternalShutdownException``), then close the node (its
``close()`` if it has one, e.g. the recorder finishing its bag segment) and shut
down (also when the signal's shutdown races the executor building its wait set).  A configuration error while building the node (a bad parameter value,
ParameterError, or one of ``configuration_errors``) exits with code 2 and a one-line
reason instead of a traceback.
"""

from __future__ import annotations

import threading
from collections.abc import Callable, Iterator
from contextlib import contextmanager

import rclpy
from rclpy._rclpy_pybind11 import RCLError
from rclpy.executors import Executor, ExternalShutdownException, MultiThreadedExecutor
from rclpy.node import Node

from heeltoe_ros.node_parameters import ParameterError
from heeltoe_ros.timed_services import MultiThreadedTimingExecutor, SingleThreadedTimingExecutor


def run_node(name: str, create: Callable[[], Node], args: list[str] | None,
             configuration_errors: tuple[type[Exception], ...], threads: int = 1) -> int:
    """Spin the node ``create()`` builds; returns the process exit code.

    ``threads`` > 1 spins a multi-threaded executor (for nodes whose callbacks wait on
    other callbacks, such as an action that calls services).  Both kinds note the reception
    times of ReceptionTimedService requests (heeltoe_ros.timed_services).
    """
    exit_with_reason: tuple[type[Exception], ...] = (ParameterError, *configuration_errors)
    rclpy.init(args=args)
    node = None
    try:
        node = create()
        executor: Executor = (MultiThreadedTimingExecutor(num_threads=threads) if threads > 1
                              else SingleThreadedTimingExecutor())
        executor.add_node(node)
        executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except RCLError:
        # A signal's shutdown can land between the executor's context check and its wait
        # set's creation; that is a shutdown too, anything else is not.
        if rclpy.ok():
            raise
    except exit_with_reason as error:
        print(f"{name}: {error}", flush=True)
        return 2
    finally:
        if node is not None:
            close = getattr(node, "close", None)
            if close is not None:
                close()
            node.destroy_node()
        rclpy.try_shutdown()
    return 0


SPINNER_STOP_TIMEOUT = 10.0
"""s to wait for a background executor's spin thread to leave its loop."""


@contextmanager
def background_node(name: str, args: list[str] | None = None,
                    threads: int = 2) -> Iterator[tuple[Node, MultiThreadedExecutor]]:
    """rclpy initialised with ``args`` and a node ``name`` spun by a MultiThreadedExecutor of
    ``threads`` in a background thread, for a client that blocks in its own thread (the main
    job, the goal client).  Stopped so that no thread is inside rcl when the node and the
    context go: the executor is shut down (which wakes its wait), its spin thread joined, the
    node destroyed, rclpy shut down.  Destroying the node or the context under a spinning
    thread can abort the process (SIGABRT) at exit."""
    rclpy.init(args=args)
    executor = MultiThreadedTimingExecutor(num_threads=threads)
    node = rclpy.create_node(name)
    executor.add_node(node)
    spinner = threading.Thread(target=executor.spin, name=f"{name} executor", daemon=True)
    spinner.start()
    try:
        yield node, executor
    finally:
        executor.shutdown(timeout_sec=5)
        spinner.join(SPINNER_STOP_TIMEOUT)
        node.destroy_node()
        rclpy.try_shutdown()
