"""Session-wide test set-up for every heeltoe package and the integration tests.

Before any test imports rclpy, each process that runs tests (the one of a serial run, or each
pytest-xdist worker) claims a ROS domain of its own and keeps DDS on loopback
(heeltoe_ros.ros_environment, the one place these are set).
Fixtures here start installed node executables as real processes in that domain
and give tests an rclpy node to talk to them.
"""

from __future__ import annotations

import os
import time
from collections import Counter
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest

try:
    # Import the installed packages first: under --import-mode=importlib a test module
    # named heeltoe_x.test.* would otherwise make the source folder shadow the package.
    import heeltoe_bringup  # noqa: F401
    import heeltoe_dynamics  # noqa: F401
    import heeltoe_optimizer  # noqa: F401
    import heeltoe_patterns  # noqa: F401
    import heeltoe_recording  # noqa: F401
    from heeltoe_ros.node_processes import NodeProcess, stop_together, wait_for_services
    from heeltoe_ros.ros_environment import claim_domain_id, isolated_environment
    from heeltoe_testing.shared_memory import remove_orphaned_shared_memory
except ImportError as error:  # pragma: no cover - a set-up problem, not a test failure
    raise SystemExit(
        "heeltoe is not built or its environment is not sourced: run scripts/test.sh "
        f"(or scripts/setup.sh and source scripts/env.sh) first ({error})"
    ) from error

REPO = Path(__file__).resolve().parent
_DOMAIN_KEY = pytest.StashKey[int]()
_WARM_UP_KEY = pytest.StashKey[float]()


def warm_up_generated_dynamics(parallel: bool = True) -> float:
    """Generate (or verify and load) the cached dynamics code and compile its kernels once,
    before any test: a fresh clone's first derivation takes ~30 s on a quiet 2-core machine,
    minutes on a loaded one, which would otherwise fall on whichever node process a test
    starts first and miss that test's deadlines.  Kane's method, which only tests use (as the
    second derivation), and the kernels only tests call (mass matrix, bias and gravity forces)
    are generated and compiled here too, as are the separate kernels the dynamics' fused pass
    (``rigid_body.motion_terms``) stands in for, the evaluation's compiled planner
    (``heeltoe_dynamics.compiled_planning``) and the realisability checks' kernel
    (``heeltoe_optimizer.compiled_checks``, through one evaluation): ``heeltoe_testing.warm_up.TASKS``,
    so that no test's time includes a derivation or a compilation.  On a warm cache this only loads
    them (about 2 s).  With ``parallel`` and cold caches the tasks first run in worker processes,
    one per core (an xdist worker passes False: the controller has filled them).  Returns the seconds it took."""
    from heeltoe_testing import warm_up

    start = time.perf_counter()
    warm_up.warm_up(parallel)
    return time.perf_counter() - start


def _distributes_tests(config: pytest.Config) -> bool:
    """Whether this process is a pytest-xdist controller, which only hands tests to its workers
    (``-n N`` with N >= 1); False for a worker and for a run without xdist (``-n 0``, ``-p no:xdist``)."""
    return config.getoption("dist", "no") != "no" and bool(config.getoption("tx", None))


def pytest_configure(config: pytest.Config) -> None:
    """Claim the process's ROS domain and warm up the generated dynamics code.

    Under pytest-xdist this runs in the controller first, which warms up (writes the caches) before it
    starts any worker, then in each worker, which only loads them.  Every process that runs tests
    (each worker, or the one process of a serial run) claims a domain of its own
    (``claim_domain_id``: an flock per domain, so also apart from other sessions' domains), so nodes of
    the same names in two workers never see each other; the controller starts no rclpy and claims none.
    """
    log_dir = Path(os.environ.get("HEELTOE_TEST_LOG_DIR", REPO / "output" / "test_logs"))
    log_dir.mkdir(parents=True, exist_ok=True)
    if not hasattr(config, "workerinput"):
        remove_orphaned_shared_memory()  # segments of nodes earlier runs SIGKILLed
    if not _distributes_tests(config):
        domain_id = claim_domain_id()
        os.environ.update(isolated_environment(domain_id, log_dir=log_dir, base={}))
        config.stash[_DOMAIN_KEY] = domain_id
    config.stash[_WARM_UP_KEY] = warm_up_generated_dynamics(parallel=not hasattr(config, "workerinput"))


@pytest.hookimpl(wrapper=True)
def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> Iterator[None]:
    """Every test that uses the session's rclpy node (every node fixture does) is a ``ros`` test
    (marked before ``-m`` selects); tests that start rclpy or node processes without these fixtures
    carry the marker themselves.  In an xdist worker, after every other hook, the tests are then
    grouped and ordered for the scheduler (``schedule_for_workers``)."""
    for item in items:
        if "ros_node" in getattr(item, "fixturenames", ()):
            item.add_marker(pytest.mark.ros)
    yield
    if hasattr(config, "workerinput"):
        schedule_for_workers(items)


SCHEDULING_WEIGHTS = {"e2e": 100.0, "slow": 15.0, "ros": 3.0}
"""Rough duration, s, the scheduler assumes for a test by its first marker of these (else
``UNMARKED_WEIGHT``), on a quiet 2-core machine: the main-job runs take 30-150 s (so they start
first, one per worker), the other slow tests 10-40 s, a node test 1-5 s, most others well under a
second."""
UNMARKED_WEIGHT = 0.1


def schedule_for_workers(items: list[pytest.Item]) -> None:
    """Group and order the tests for ``--dist loadgroup`` (xdist hands out work units in
    collection order, a unit being a test or an ``xdist_group``).

    A test that uses a module- or class-scoped fixture (a module's shared nodes, a computed
    cycle) joins its module's group, so the fixture is set up in one worker, not in each.  Units
    are then ordered by their assumed duration (``SCHEDULING_WEIGHTS``), longest first, so the
    main-job runs start at once instead of forming the tail; a unit's tests keep their order.
    Every worker collects and orders alike, as xdist requires."""
    def shares_a_fixture(item: pytest.Item) -> bool:
        fixture_info = getattr(item, "_fixtureinfo", None)  # no public API lists an item's fixture scopes
        if fixture_info is None:
            return False
        return any(definitions[-1].scope in ("module", "class", "package")
                   for definitions in fixture_info.name2fixturedefs.values() if definitions)

    def weight(item: pytest.Item) -> float:
        return next((w for name, w in SCHEDULING_WEIGHTS.items() if item.get_closest_marker(name)),
                    UNMARKED_WEIGHT)

    units: dict[str, list[pytest.Item]] = {}
    for item in items:
        if item.get_closest_marker("xdist_group") is None and shares_a_fixture(item):
            item.add_marker(pytest.mark.xdist_group(item.nodeid.split("::", 1)[0]))
        group = item.get_closest_marker("xdist_group")
        key = item.nodeid if group is None else str(group.args[0] if group.args else group.kwargs.get("name"))
        units.setdefault(key, []).append(item)
    ordered = sorted(units.values(), key=lambda unit: -sum(weight(item) for item in unit))  # stable
    items[:] = [item for unit in ordered for item in unit]


def pytest_report_header(config: pytest.Config) -> str:
    if _DOMAIN_KEY in config.stash:
        network = (f"ROS_DOMAIN_ID={os.environ['ROS_DOMAIN_ID']} "
                   f"ROS_AUTOMATIC_DISCOVERY_RANGE={os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE']}")
    else:
        network = "each xdist worker claims a ROS domain of its own, DDS on loopback"
    return f"{network}; generated dynamics code ready in {config.stash[_WARM_UP_KEY]:.1f} s"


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


GRAPH_LEAVE_TIMEOUT = 15.0
"""s for a stopped node's services to leave the graph: at once after a clean stop, within the
5 s DDS lease (heeltoe_ros/fastdds_profile.xml) after a kill."""


class NodeStarter:
    """Starts installed node executables for tests, waiting for their services, and stops them."""

    def __init__(self, ros_node, log_dir: Path, before_start: Callable[[], None] = lambda: None) -> None:
        self.ros_node = ros_node
        self.log_dir = log_dir
        self.before_start = before_start
        self.started: list[NodeProcess] = []
        self.offered: Counter[str] = Counter()
        """Services waited for at each start, counted once per started node."""

    def start(self, package: str, executable: str, services: list[str] = (),
              parameters: dict[str, object] | None = None, arguments: list[str] = (),
              timeout: float = 30.0, memory_limit: int | None = None) -> NodeProcess:
        arguments = list(arguments)
        if parameters:
            arguments.append("--ros-args")
            for name, value in parameters.items():
                arguments += ["-p", f"{name}:={_parameter_text(value)}"]
        self.before_start()
        node_process = NodeProcess.start(package, executable, self.log_dir / f"{executable}-{len(self.started)}.log",
                                         arguments, memory_limit=memory_limit)
        self.started.append(node_process)
        self.offered.update(set(services))
        missing = wait_for_services(self.ros_node, list(services), timeout)
        if missing or not node_process.running:
            node_process.stop()
            pytest.fail(f"{executable} did not offer {missing} within {timeout} s "
                        f"(exit code {node_process.process.returncode}); log:\n{node_process.log()}")
        return node_process

    def stop_all(self) -> None:
        """Stop every node started here (together), then wait until their services have left the graph, so
        that the next test's wait for a service is not answered by a node that is gone (services
        of the same name that other nodes offer are left to them)."""
        servers = {name: self.ros_node.count_services(name) for name in self.offered}
        stop_together(self.started[::-1])
        self.started.clear()
        expected = {name: max(servers[name] - count, 0) for name, count in self.offered.items()}
        self.offered.clear()

        def lingering() -> list[str]:
            return [name for name, most in expected.items() if self.ros_node.count_services(name) > most]

        deadline = time.monotonic() + GRAPH_LEAVE_TIMEOUT
        while lingering() and time.monotonic() < deadline:
            time.sleep(0.05)
        if lingering():
            pytest.fail(f"stopped nodes' services {lingering()} still in the graph after {GRAPH_LEAVE_TIMEOUT} s")


@pytest.fixture
def start_node(request, ros_node, tmp_path: Path) -> Iterator[Callable[..., NodeProcess]]:
    """Start installed node executables; each is stopped cleanly when the test ends.

    ``start_node(package, executable, services=[...], parameters={...}, timeout=30)``
    returns once every named service is visible, or fails the test with the
    node's log.  ``memory_limit`` (bytes) caps the node's address space, for tests of
    requests that once exhausted memory.  Shared nodes (``shared_node``) the test has not
    asked for are stopped first.
    """
    def stop_unasked_shared_nodes() -> None:
        shared = request.config.stash.get(_SHARED_NODES_KEY, None)
        if shared is not None:
            shared.stop_unasked()

    starter = NodeStarter(ros_node, tmp_path, stop_unasked_shared_nodes)
    yield starter.start
    starter.stop_all()


class SharedNodes:
    """Nodes kept running across consecutive tests of a module that only ask them questions
    (no parameter change, no kill, no state a later test could see), so that each is not
    started per test.  A test that does not use ``shared_node`` stops them all first
    (``_stop_shared_nodes_unless_used``), and starting a node, shared or the test's own,
    stops the shared nodes the current test has not asked for.  So no shared node answers on a
    name a node started after it offers unless one test asked for both."""

    def __init__(self, ros_node, log_dir: Path) -> None:
        self.ros_node = ros_node
        self.log_dir = log_dir
        self.running: dict[str, NodeStarter] = {}
        self.asked: set[str] = set()
        """Keys of the nodes the current test asked for."""
        self.starts = 0

    def begin_test(self) -> None:
        self.asked = set()

    def get(self, package: str, executable: str, services: list[str] = (),
            parameters: dict[str, object] | None = None, arguments: list[str] = (),
            timeout: float = 30.0, memory_limit: int | None = None) -> NodeProcess:
        key = repr((package, executable, sorted(services), sorted((parameters or {}).items()), list(arguments),
                    memory_limit))
        self.asked.add(key)
        starter = self.running.get(key)
        if starter is None or not starter.started[-1].running:
            self.stop_unasked()
            self.starts += 1
            starter = self.running[key] = NodeStarter(self.ros_node, self.log_dir / f"start-{self.starts}")
            starter.start(package, executable, services, parameters, arguments, timeout, memory_limit)
        return starter.started[-1]

    def stop_unasked(self) -> None:
        for key in [key for key in self.running if key not in self.asked]:
            self.running.pop(key).stop_all()

    def stop_all(self) -> None:
        while self.running:
            self.running.popitem()[1].stop_all()


_SHARED_NODES_KEY = pytest.StashKey[SharedNodes]()


@pytest.fixture(scope="module")
def shared_nodes(request, ros_node, tmp_path_factory) -> Iterator[SharedNodes]:
    """The module's SharedNodes, all stopped when the module's tests end."""
    nodes = SharedNodes(ros_node, tmp_path_factory.mktemp("shared_nodes"))
    request.config.stash[_SHARED_NODES_KEY] = nodes
    yield nodes
    nodes.stop_all()
    del request.config.stash[_SHARED_NODES_KEY]


@pytest.fixture
def shared_node(shared_nodes) -> Callable[..., NodeProcess]:
    """``shared_node(...)``, arguments as ``start_node``'s: the running node started with exactly
    these arguments by an earlier test of this module, else a new one, kept for the next test.
    Only for tests that leave the node as they found it: a test that changes a node's
    parameters, stops or kills it, or needs its start-up state starts its own (``start_node``)."""
    shared_nodes.begin_test()
    return shared_nodes.get


@pytest.fixture(autouse=True)
def _stop_shared_nodes_unless_used(request) -> None:
    if "shared_nodes" not in request.fixturenames:
        nodes = request.config.stash.get(_SHARED_NODES_KEY, None)
        if nodes is not None:
            nodes.stop_all()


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


@pytest.fixture
def executor_with(ros_node):
    """``(add, thread)``: ``add(name)`` creates a node (in the context ``ros_node`` initialised)
    spun by a MultiThreadedExecutor in ``thread``, which the test starts; all are shut down
    after the test."""
    import threading

    import rclpy
    from rclpy.executors import MultiThreadedExecutor

    nodes = []
    executor = MultiThreadedExecutor()

    def add(name):
        node = rclpy.create_node(name)
        nodes.append(node)
        executor.add_node(node)
        return node

    thread = threading.Thread(target=executor.spin, daemon=True)
    yield add, thread
    executor.shutdown()
    if thread.is_alive():
        thread.join(10.0)  # no spinning thread inside rcl while its nodes are destroyed
    for node in nodes:
        node.destroy_node()


@pytest.fixture
def spin_wait(spin_until):
    """``spin_wait(future, timeout)``: spin the test node until ``future`` is done (True) or
    ``timeout`` s have passed (False): how the shared service clients wait in a test."""
    return lambda future, timeout: spin_until(future.done, timeout)


@pytest.fixture
def call_service(ros_node, spin_wait):
    """``call_service(service_type, name, request, timeout=10, retries=0)``: the response, or a failed test.

    The call goes through heeltoe_optimizer.ros.service_client.ServiceClient: it has a
    deadline and is preceded by a handshake, here before every call, since a test may
    have restarted the server since its last call.  ``retries`` resend the request after
    a missed deadline, which may serve it twice: use them only for requests without side
    effects, such as a Trigger (which has no handshake request) that only reads.
    """
    from heeltoe_optimizer.ros.service_client import ServiceCallError, ServiceClient

    clients = {}

    def call(service_type, name: str, request, timeout: float = 10.0, retries: int = 0):
        client = clients.get(name)
        if client is None:
            client = clients[name] = ServiceClient(ros_node, service_type, name, wait=spin_wait,
                                                   handshake_every_call=True)
        try:
            return client.call(request, timeout, retries)
        except ServiceCallError as error:
            pytest.fail(str(error))

    yield call
    for client in clients.values():
        client.destroy()


@pytest.fixture
def optimisation_goals(ros_node, spin_wait):
    """``optimisation_goals()``: a new heeltoe_optimizer.ros.service_client.OptimizeGaitClient of
    ``/optimize_gait`` for the test node, destroyed after the test.  Start the optimiser with
    ``feedback_subscribers`` >= 1, so that it waits for the client's feedback subscriber."""
    from heeltoe_optimizer.ros.service_client import OptimizeGaitClient

    clients = []

    def make() -> OptimizeGaitClient:
        clients.append(OptimizeGaitClient(ros_node, "/optimize_gait", wait=spin_wait))
        return clients[-1]

    yield make
    for client in clients:
        client.destroy()
