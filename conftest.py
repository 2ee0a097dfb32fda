"""Session-wide test set-up for every heeltoe package and the integration tests.

Before any test imports rclpy, the session claims a ROS domain of its own and keeps
DDS on loopback (heeltoe_planner.ros_environment, the one place these are set).
Fixtures here start installed node executables as real processes in that domain
and give tests an rclpy node to talk to them.
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest

try:
    # Import the installed packages first: under --import-mode=importlib a test module
    # named heeltoe_x.test.* would otherwise make the source folder shadow the package.
    import heeltoe_dynamics  # noqa: F401
    import heeltoe_optimizer  # noqa: F401
    from heeltoe_planner.node_processes import NodeProcess, wait_for_services
    from heeltoe_planner.ros_environment import claim_domain_id, isolated_environment, remove_orphaned_shared_memory
except ImportError as error:  # pragma: no cover - a set-up problem, not a test failure
    raise SystemExit(
        "heeltoe is not built or its environment is not sourced: run scripts/test.sh "
        f"(or scripts/setup.sh and source scripts/env.sh) first ({error})"
    ) from error

REPO = Path(__file__).resolve().parent
_DOMAIN_KEY = pytest.StashKey[int]()


def pytest_configure(config: pytest.Config) -> None:
    log_dir = Path(os.environ.get("HEELTOE_TEST_LOG_DIR", REPO / "output" / "test_logs"))
    log_dir.mkdir(parents=True, exist_ok=True)
    domain_id = claim_domain_id()
    os.environ.update(isolated_environment(domain_id, log_dir=log_dir, base={}))
    remove_orphaned_shared_memory()  # segments of nodes earlier runs SIGKILLed
    config.stash[_DOMAIN_KEY] = domain_id


def pytest_report_header(config: pytest.Config) -> str:
    return (f"ROS_DOMAIN_ID={os.environ['ROS_DOMAIN_ID']} "
            f"ROS_AUTOMATIC_DISCOVERY_RANGE={os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE']}")


@pytest.fixture(scope="session")
def ros_node():
    """An rclpy node of the test process, in the session's isolated domain."""
    import rclpy

    rclpy.init()
    node = rclpy.create_node(f"heeltoe_test_{os.getpid()}")
    try:
        yield node
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


@pytest.fixture
def start_node(ros_node, tmp_path: Path) -> Iterator[Callable[..., NodeProcess]]:
    """Start installed node executables; each is stopped cleanly when the test ends.

    ``start_node(package, executable, services=[...], parameters={...}, timeout=30)``
    returns once every named service is visible, or fails the test with the
    node's log.
    """
    started: list[NodeProcess] = []

    def start(package: str, executable: str, services: list[str] = (),
              parameters: dict[str, object] | None = None, arguments: list[str] = (),
              timeout: float = 30.0) -> NodeProcess:
        arguments = list(arguments)
        if parameters:
            arguments.append("--ros-args")
            for name, value in parameters.items():
                arguments += ["-p", f"{name}:={_parameter_text(value)}"]
        node_process = NodeProcess.start(package, executable, tmp_path / f"{executable}-{len(started)}.log",
                                         arguments)
        started.append(node_process)
        missing = wait_for_services(ros_node, list(services), timeout)
        if missing or not node_process.running:
            node_process.stop()
            pytest.fail(f"{executable} did not offer {missing} within {timeout} s "
                        f"(exit code {node_process.process.returncode}); log:\n{node_process.log()}")
        return node_process

    yield start
    for node_process in reversed(started):
        node_process.stop()


def _parameter_text(value: object) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (list, tuple)):
        return "[" + ",".join(_parameter_text(item) for item in value) + "]"
    return str(value)


@pytest.fixture
def spin_until(ros_node):
    """``spin_until(condition, timeout)``: spin the test node until ``condition()`` holds or
    ``timeout`` s have passed; returns ``condition()``."""
    import rclpy

    def spin(condition, timeout: float) -> bool:
        deadline = time.monotonic() + timeout
        while not condition() and time.monotonic() < deadline:
            rclpy.spin_once(ros_node, timeout_sec=0.05)
        return condition()

    return spin


REPEATABLE_SERVICES = {"/plan_gaits", "/evaluate_gaits", "/list_patterns", "/recorder_status"}
"""heeltoe services whose requests have no side effect: a lost exchange is simply asked again."""


def refused_request(name: str):
    """A request the heeltoe service ``name`` refuses at once, without side effects, or None.

    ``/plan_gait`` would publish what it plans, ``/get_pattern`` hand it to the controller and
    ``/compute_dynamics`` publish nothing but cost a cycle: these are refused before any of it.
    """
    from heeltoe_msgs.srv import ComputeDynamics, GetPattern, PlanGait
    from heeltoe_planner.gait_parameters import GaitParameters
    from heeltoe_planner.messages import parameters_to_message

    if name == "/plan_gait":
        return PlanGait.Request(parameters=parameters_to_message(GaitParameters(speed=-1.0)))
    if name == "/get_pattern":
        return GetPattern.Request(speed=0.3, objective="no such objective")
    if name == "/compute_dynamics":
        return ComputeDynamics.Request(double_support_split="no such split")
    return None


@pytest.fixture
def call_service(ros_node):
    """``call_service(service_type, name, request, timeout=10)``: a call with a deadline.

    A server that dies never answers (rclpy issue 367), so on time-out the future is
    cancelled and dropped and the test fails instead of hanging.  A server started a
    moment ago can also drop the first exchange with a new client: the client sees the
    service before the server has matched the client's endpoints, and rmw_fastrtps then
    loses the request or gives up on the response after 100 ms (rmw_fastrtps#390, #467).
    So each request to a heeltoe service follows a handshake with a ``refused_request``,
    resent until answered, and requests to ``REPEATABLE_SERVICES`` are resent after a
    time-out (twice); any other request is sent once, since a lost response means it
    was served.
    """
    import rclpy

    clients = {}

    def exchange(client, request, timeout: float, attempts: int):
        for _ in range(attempts):
            future = client.call_async(request)
            rclpy.spin_until_future_complete(ros_node, future, timeout_sec=timeout)
            if future.done():
                return future.result()
            future.cancel()
            client.remove_pending_request(future)
        return None

    def call(service_type, name: str, request, timeout: float = 10.0):
        client = clients.get(name)
        if client is None:
            client = clients[name] = ros_node.create_client(service_type, name)
        if not client.wait_for_service(timeout_sec=timeout):
            pytest.fail(f"service {name} is not available")
        handshake = refused_request(name)
        if handshake is not None:  # every call: the server may be a new process since the last
            refused = exchange(client, handshake, 2.0, 10)
            assert refused is not None and not refused.success, f"{name} did not refuse a handshake request"
        attempts = 3 if name in REPEATABLE_SERVICES else 1
        response = exchange(client, request, timeout, attempts)
        if response is None:
            pytest.fail(f"service {name} did not answer within {timeout} s ({attempts} attempt(s))")
        return response

    yield call
    for client in clients.values():
        ros_node.destroy_client(client)


@pytest.fixture
def optimisation_goals(ros_node):
    """``optimisation_goals()``: a client of ``/optimize_gait`` that sends goals safely.

    Its ``send(goal, on_feedback)`` first shakes hands with a refused goal (speed -1,
    aborted at once), resent until answered: the server can lose the first exchange with
    a new client (see ``call_service``), and a real goal must not be sent twice.  Its
    ``result(handle, timeout)`` asks for the result again every few seconds, since
    asking has no side effect and one answer may be lost the same way.  The optimiser
    itself should be started with ``feedback_subscribers`` >= 1, so that it does not
    publish feedback before it has discovered this client's feedback subscriber.
    """
    import rclpy
    from rclpy.action import ActionClient

    from heeltoe_msgs.action import OptimizeGait

    clients = []

    class Goals:
        def __init__(self) -> None:
            self.client = ActionClient(ros_node, OptimizeGait, "/optimize_gait")
            clients.append(self.client)
            self.answered = False

        def _send_once(self, goal, on_feedback, timeout: float):
            sent = self.client.send_goal_async(goal, feedback_callback=on_feedback)
            rclpy.spin_until_future_complete(ros_node, sent, timeout_sec=timeout)
            return sent.result() if sent.done() else None

        def send(self, goal, on_feedback=None, timeout: float = 10.0):
            """The accepted goal's handle."""
            assert self.client.wait_for_server(timeout_sec=timeout), "/optimize_gait is not available"
            if not self.answered:
                refused = OptimizeGait.Goal(speed=-1.0, objective="min_energy")
                self.answered = any(self._send_once(refused, None, 2.0) is not None for _ in range(10))
                assert self.answered, "/optimize_gait did not answer a goal in 10 attempts"
            handle = self._send_once(goal, on_feedback, timeout)
            assert handle is not None and handle.accepted, "the goal was not accepted"
            return handle

        def result(self, handle, timeout: float, while_waiting=lambda: None):
            """The goal's result (its ``.status`` and ``.result``), or None after ``timeout`` s;
            ``while_waiting()`` is called between spins."""
            deadline = time.monotonic() + timeout
            while time.monotonic() < deadline:
                asked = handle.get_result_async()
                ask_again = min(deadline, time.monotonic() + 5.0)
                while not asked.done() and time.monotonic() < ask_again:
                    rclpy.spin_once(ros_node, timeout_sec=0.1)
                    while_waiting()
                if asked.done():
                    return asked.result()
            return None

    yield Goals
    for client in clients:
        client.destroy()
