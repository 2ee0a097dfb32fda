"""Calls to heeltoe's services that survive a server's first moments and its death.

Two failures of plain ``call_async`` are handled here, for every client of the suite
(the optimiser's service loop, the main job, the tests):

* A server that died never answers (rclpy issue 367): every call has a deadline, after
  which the request is withdrawn and, if ``retries`` allow, sent again.  A server that
  leaves the ROS graph while a call waits ends that wait early: a call gives up once the
  service has been absent for ``availability_timeout`` s, and a retry waits that long for
  it to come back, so a dead server costs about ``(1 + retries) * availability_timeout``
  s plus the DDS lease in which its death is noticed, not the calls' deadlines.
* A client that sees a service may still be unknown to the server: rmw_fastrtps then
  loses the request, or drops the response after waiting 100 ms for the client's reader
  to be matched (rmw_fastrtps issues 390 and 467).  So a client's first request is a
  handshake, a request of the same type that its server answers at once and without
  side effects (``handshake_request``), sent again until answered.  An answer proves
  both directions; only then is the real request sent, once, and a request with side
  effects (plan_gait publishes, get_pattern drives the controller) is never doubled by
  that first exchange being lost.

And one race of rclpy's own action client is closed (``RegisteringActionClient``): a goal
sent from a thread other than the executor's could lose its response for good.
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable

from action_msgs.msg import GoalStatus
from rclpy.action import ActionClient
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.exceptions import InvalidHandle
from rclpy.node import Node
from rclpy.task import Future

PRESENCE_POLL = 0.25
"""s between checks, while a call waits, that its server is still in the ROS graph."""

HANDSHAKE_TIMEOUT = 2.0
"""s, deadline of one handshake exchange; a handshake tries for as long as the call it precedes may take."""

GOAL_ENDED = frozenset({GoalStatus.STATUS_SUCCEEDED, GoalStatus.STATUS_CANCELED, GoalStatus.STATUS_ABORTED})

FutureWait = Callable[[Future, float], bool]
"""``wait(future, timeout)``: True once ``future`` is done, False after ``timeout`` s."""


class ServiceCallError(RuntimeError):
    """A service did not answer in time, even after retries."""


def done_within(future: Future, timeout: float) -> bool:
    """Wait for ``future`` in a thread that does not spin (an executor spins elsewhere)."""
    done = threading.Event()
    future.add_done_callback(lambda _: done.set())
    return done.wait(timeout)


def answered_within(exchange: Callable[[], object | None], timeout: float) -> bool:
    """Repeat ``exchange()`` (one handshake of HANDSHAKE_TIMEOUT s, None if unanswered) until
    it is answered, as often as fits in ``timeout`` s."""
    return any(exchange() is not None for _ in range(max(1, math.ceil(timeout / HANDSHAKE_TIMEOUT))))


def handshake_request(service_type: type):
    """A request of the heeltoe service type that its server answers at once and without
    side effects (most are refused as invalid), or None for any other type."""
    from heeltoe_msgs.srv import ComputeDynamics, EvaluateGaits, GetPattern, ListPatterns, PlanGait, PlanGaits
    from heeltoe_planner.gait_parameters import GaitParameters
    from heeltoe_planner.ros.messages import parameters_to_message

    requests = {
        PlanGait: lambda: PlanGait.Request(parameters=parameters_to_message(GaitParameters(speed=-1.0))),
        PlanGaits: lambda: PlanGaits.Request(parameters=[]),
        ComputeDynamics: lambda: ComputeDynamics.Request(cycles=[]),
        EvaluateGaits: lambda: EvaluateGaits.Request(double_support_split="no such split"),
        GetPattern: lambda: GetPattern.Request(speed=0.0, objective="no such objective"),
        ListPatterns: lambda: ListPatterns.Request(objective="no such objective"),
    }
    make = requests.get(service_type)
    return None if make is None else make()


def handshake_goal():
    """An OptimizeGait goal the optimiser aborts at once (speed -1): the action's handshake."""
    from heeltoe_msgs.action import OptimizeGait
    from heeltoe_patterns.pattern_store import Objective

    return OptimizeGait.Goal(speed=-1.0, objective=Objective.MIN_ENERGY)


class ServiceClient:
    """A client of one service whose calls have a deadline and begin with a handshake.

    ``wait`` decides how a call waits for its answer: by default from a thread that does
    not spin (``done_within``); a single-threaded caller passes a function that spins.
    The handshake is made before the first call, again after a call missed its deadline
    (the server may have been restarted), and, with ``handshake_every_call``, before
    every call, for a caller that cannot know whether the server is the same process.
    """

    def __init__(self, node: Node, service_type: type, name: str, *, wait: FutureWait = done_within,
                 handshake_every_call: bool = False) -> None:
        self.node, self.name, self.wait = node, name, wait
        self.client = node.create_client(service_type, name, callback_group=ReentrantCallbackGroup())
        self.handshake = handshake_request(service_type)
        self.handshake_every_call = handshake_every_call
        self.shaken = False

    def call(self, request, timeout: float, retries: int = 0, availability_timeout: float | None = None):
        """The response, or ServiceCallError after ``1 + retries`` failed attempts.

        An attempt fails when the server misses the deadline of ``timeout`` s, or when it is
        absent from the ROS graph for ``availability_timeout`` s (default ``timeout``):
        before the request is sent, or while its answer is awaited (the server died).
        """
        absence = timeout if availability_timeout is None else min(availability_timeout, timeout)
        failures = []
        for attempt in range(1 + retries):
            if not self.client.wait_for_service(timeout_sec=absence):
                failures.append(f"not available within {absence:g} s")
            elif (self.handshake_every_call or not self.shaken) and not self.shake_hands(timeout):
                failures.append(f"answered no handshake within {timeout:g} s")
            else:
                response = self.exchange(request, timeout, absence)
                if response is not None:
                    return response
                self.shaken = False
                failures.append(f"no answer within {timeout:g} s" if self.client.service_is_ready()
                                else f"left the ROS graph before answering (absent {absence:g} s)")
            self.node.get_logger().warning(f"{self.name} {failures[-1]} (attempt {attempt + 1})")
        raise ServiceCallError(f"{self.name} did not answer within {timeout:g} s after {1 + retries} attempts "
                               f"({'; '.join(failures)})")

    def shake_hands(self, timeout: float) -> bool:
        """Send the handshake request until it is answered, for at most about ``timeout`` s."""
        self.shaken = self.handshake is None or answered_within(
            lambda: self.exchange(self.handshake, HANDSHAKE_TIMEOUT), timeout)
        return self.shaken

    def exchange(self, request, timeout: float, absence: float | None = None):
        """One request; its response, or None (the request withdrawn) after ``timeout`` s, or once
        the server has been absent from the graph for ``absence`` s (never, if None)."""
        future = self.client.call_async(request)
        deadline = time.monotonic() + timeout
        absent_since = None
        while (left := deadline - time.monotonic()) > 0:
            if self.wait(future, min(left, PRESENCE_POLL)):
                if future.result() is not None:
                    return future.result()
                break
            if absence is None:
                continue
            if self.client.service_is_ready():
                absent_since = None
            elif absent_since is None:
                absent_since = time.monotonic()
            elif time.monotonic() - absent_since >= absence:
                break
        future.cancel()
        self.client.remove_pending_request(future)
        return None

    def destroy(self) -> None:
        self.node.destroy_client(self.client)


class RegisteringActionClient(ActionClient):
    """rclpy's ActionClient without two races of Jazzy's rclpy.

    Issue 1123: ``send_goal_async`` and the cancel and result requests send first and
    register the request's sequence number after; an executor thread that takes the
    response in between drops it ("Ignoring unexpected goal response") and the future
    never completes.  Here sending and registering hold a lock that processing a response
    waits for.

    Destroying the client while an executor spins its node in another thread: the executor
    lists the node's waitables, then enters each, skipping (not counting) one destroyed
    meanwhile, but adds that one to its wait set all the same, and the RCLError "action
    client pointer is invalid" ends the executor's thread (the main job's, which then
    answered nothing: seen at load 8; reproduced in test_service_client).  Here
    a destroyed client adds nothing to a wait set, is never ready and has nothing to take.
    """

    def __init__(self, *args, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self._registering = threading.Lock()

    def send_goal_async(self, *args, **kwargs):
        with self._registering:
            return super().send_goal_async(*args, **kwargs)

    def _cancel_goal_async(self, goal_handle):
        with self._registering:
            return super()._cancel_goal_async(goal_handle)

    def _get_result_async(self, goal_handle):
        with self._registering:
            return super()._get_result_async(goal_handle)

    async def execute(self, taken_data):
        with self._registering:  # any request whose response this may be is registered now
            pass
        await super().execute(taken_data)

    def add_to_wait_set(self, wait_set) -> None:
        try:
            with self:  # the handle, kept from destruction meanwhile; InvalidHandle once destroyed
                super().add_to_wait_set(wait_set)
        except InvalidHandle:  # destroyed: the executor did not count it either
            pass

    def is_ready(self, wait_set) -> bool:
        try:
            with self:
                return super().is_ready(wait_set)
        except InvalidHandle:
            return False

    def take_data(self):
        try:
            with self:
                return super().take_data()
        except InvalidHandle:
            return {}


class OptimizeGaitClient:
    """A client of the OptimizeGait action whose goals are sent once and whose results are not lost.

    Sending a goal and asking for its result are service exchanges underneath, open to
    the same first-exchange loss: ``send`` first shakes hands with ``handshake_goal``
    (resent until answered) and then sends the real goal once; ``result`` asks again
    for the result of an ended goal whose answer did not come, which has no side effect.
    The optimiser should also be told to wait for this client's feedback subscriber (its
    ``feedback_subscribers`` parameter).
    """

    def __init__(self, node: Node, name: str = "optimize_gait", *, wait: FutureWait = done_within) -> None:
        from heeltoe_msgs.action import OptimizeGait

        self.name, self.wait = name, wait
        self.action = RegisteringActionClient(node, OptimizeGait, name, callback_group=ReentrantCallbackGroup())
        self.shaken = False

    def send(self, goal, feedback_callback=None, timeout: float = 30.0):
        """The accepted goal's handle; ServiceCallError if the server does not answer or refuses."""
        if not self.action.wait_for_server(timeout_sec=timeout):
            raise ServiceCallError(f"the {self.name} action is not available")
        if not self.shaken:
            self.shaken = answered_within(lambda: self.send_once(handshake_goal(), None, HANDSHAKE_TIMEOUT), timeout)
            if not self.shaken:
                raise ServiceCallError(f"{self.name} answered no handshake goal within {timeout} s")
        handle = self.send_once(goal, feedback_callback, timeout)
        if handle is None:
            raise ServiceCallError(f"{self.name} did not answer the goal within {timeout} s")
        if not handle.accepted:
            raise ServiceCallError(f"{self.name} refused the goal")
        return handle

    def send_once(self, goal, feedback_callback, timeout: float):
        """The goal's handle, or None after ``timeout`` s."""
        sent = self.action.send_goal_async(goal, feedback_callback=feedback_callback)
        return sent.result() if self.wait(sent, timeout) else None

    def result(self, handle, timeout: float, ask_every: float = 5.0):
        """The goal's result response (``.status``, ``.result``); ServiceCallError after ``timeout`` s.

        The server holds a result request until the goal ends, so the request is sent
        again only when the goal's status says it has ended and ``ask_every`` s have
        brought no answer: a long goal does not pile up requests, each to be answered
        with a whole pattern.
        """
        deadline = time.monotonic() + timeout
        asked = handle.get_result_async()
        while (left := deadline - time.monotonic()) > 0:
            if self.wait(asked, min(left, ask_every)):
                return asked.result()
            if handle.status in GOAL_ENDED:
                asked = handle.get_result_async()
        raise ServiceCallError(f"{self.name}: no result within {timeout:.0f} s")

    def destroy(self) -> None:
        self.action.destroy()
