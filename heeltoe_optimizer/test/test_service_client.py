"""The shared service and action clients over real DDS: deadline, handshake, retries, nothing
sent twice, no response lost to rclpy's registration race."""

import threading
import time

import pytest
from action_msgs.msg import GoalStatus
from rclpy.action import ActionClient, ActionServer, GoalResponse
from rclpy.callback_groups import ReentrantCallbackGroup

from heeltoe_msgs.action import OptimizeGait
from heeltoe_msgs.srv import PlanGait
from heeltoe_optimizer.ros.service_client import (
    HANDSHAKE_TIMEOUT,
    OptimizeGaitClient,
    RegisteringActionClient,
    ServiceCallError,
    ServiceClient,
    done_within,
)
from heeltoe_planner.gait_parameters import GaitParameters
from heeltoe_planner.ros.messages import parameters_to_message


def real_request(speed: float) -> PlanGait.Request:
    return PlanGait.Request(parameters=parameters_to_message(GaitParameters(speed=speed)))


@pytest.fixture
def slow_first_server(executor_with):
    """A PlanGait stand-in whose first answer comes after the handshake deadline; it logs
    every request's speed in the order served."""
    add, thread = executor_with
    server, client_node = add("handshake_server"), add("handshake_client")
    served: list[float] = []
    lock = threading.Lock()

    def handle(request, response):
        with lock:
            served.append(request.parameters.speed)
            first = len(served) == 1
        if first:
            time.sleep(HANDSHAKE_TIMEOUT + 0.5)  # the client has given this exchange up by now
        response.success = request.parameters.speed > 0.0
        response.message = f"{request.parameters.speed:.2f}"
        return response

    server.create_service(PlanGait, "handshake_plan_gait", handle)
    thread.start()
    return client_node, served


def test_the_request_is_served_once_after_a_handshake_that_outlived_its_deadline(slow_first_server):
    client_node, served = slow_first_server
    client = ServiceClient(client_node, PlanGait, "handshake_plan_gait")
    response = client.call(real_request(0.3), timeout=10.0)
    assert response.success and response.message == "0.30"
    # Two handshakes (the first answered too late and withdrawn), then the request, once.
    assert served == [-1.0, -1.0, 0.3]
    again = client.call(real_request(0.4), timeout=10.0)  # the same server: no new handshake
    assert again.message == "0.40" and served == [-1.0, -1.0, 0.3, 0.4]
    client.destroy()


def test_a_missing_service_fails_with_a_reason_after_the_retries(executor_with):
    add, thread = executor_with
    node = add("lonely_client")
    thread.start()
    client = ServiceClient(node, PlanGait, "nobody_serves_this")
    with pytest.raises(ServiceCallError, match=r"nobody_serves_this did not answer within 0\.5 s after 2 attempts"):
        client.call(real_request(0.3), timeout=0.5, retries=1)
    client.destroy()


class HandleStandIn:
    """Stands in for an action client's rcl handle: what a subclass does not define goes to it."""

    def __init__(self, handle) -> None:
        self._handle = handle

    def __getattr__(self, name):
        return getattr(self._handle, name)


class SlowToRegister(HandleStandIn):
    """Goal requests leave a gap of 0.3 s before the client registers them, as a preempted
    sending thread would."""

    def send_goal_request(self, request):
        sequence_number = self._handle.send_goal_request(request)
        time.sleep(0.3)  # the executor thread takes the response meanwhile
        return sequence_number


@pytest.mark.parametrize("client_class", [ActionClient, RegisteringActionClient], ids=["rclpy", "heeltoe"])
def test_a_goal_response_that_outruns_its_registration_is_kept(executor_with, client_class):
    """rclpy issue 1123: rclpy's own client loses the response (the control case shows the
    race is real here); heeltoe's completes the goal's future."""
    add, thread = executor_with
    server_node, client_node = add("race_server"), add("race_client")

    def execute(goal_handle):
        goal_handle.succeed()
        return OptimizeGait.Result(success=True)

    server = ActionServer(server_node, OptimizeGait, "race_optimize_gait", execute_callback=execute,
                          goal_callback=lambda _: GoalResponse.ACCEPT, callback_group=ReentrantCallbackGroup())
    client = client_class(client_node, OptimizeGait, "race_optimize_gait", callback_group=ReentrantCallbackGroup())
    thread.start()
    assert client.wait_for_server(timeout_sec=10)
    client._client_handle = SlowToRegister(client._client_handle)
    sent = client.send_goal_async(OptimizeGait.Goal(speed=0.3, objective="min_energy"))
    answered = done_within(sent, 3.0)
    assert answered == (client_class is RegisteringActionClient)
    if answered:
        assert sent.result().accepted
    client.destroy()
    server.destroy()


class FirstResultRequestLost(HandleStandIn):
    """Loses the first result request (as a server that has not matched the client's reader
    yet would lose its answer) and counts the result requests sent."""

    def __init__(self, handle) -> None:
        super().__init__(handle)
        self.result_requests = 0

    def send_result_request(self, request):
        self.result_requests += 1
        if self.result_requests == 1:
            return 1_000_000  # a sequence number no answer will carry
        return self._handle.send_result_request(request)


def test_a_lost_result_is_asked_for_again_once_the_goal_has_ended(executor_with, ros_node, spin_wait):
    """While the goal runs (1.5 s) nothing is re-sent, however short ``ask_every``; once its
    status says it ended, the unanswered request is sent again and answered."""
    add, thread = executor_with
    server_node = add("result_server")

    def execute(goal_handle):
        time.sleep(1.5)
        goal_handle.succeed()
        return OptimizeGait.Result(success=True, generations=7)

    server = ActionServer(server_node, OptimizeGait, "result_optimize_gait", execute_callback=execute,
                          goal_callback=lambda _: GoalResponse.ACCEPT, callback_group=ReentrantCallbackGroup())
    thread.start()
    goals = OptimizeGaitClient(ros_node, "result_optimize_gait", wait=spin_wait)
    handle = goals.send(OptimizeGait.Goal(speed=0.3, objective="min_energy"), timeout=10.0)
    lossy = goals.action._client_handle = FirstResultRequestLost(goals.action._client_handle)
    result = goals.result(handle, 20.0, ask_every=0.2)
    assert result.status == GoalStatus.STATUS_SUCCEEDED and result.result.generations == 7
    assert lossy.result_requests == 2
    goals.destroy()
    server.destroy()


def test_clients_destroyed_while_an_executor_spins_their_node_leave_the_executor_spinning(executor_with):
    """The main job destroys its OptimizeGaitClient while its executor thread spins the node.  With
    rclpy's ActionClient that thread died within 1 to 26 of these cycles (RCLError "action client
    pointer is invalid": the executor adds a client destroyed after it listed the node's waitables),
    and the main job answered nothing after; heeltoe's client adds nothing once destroyed."""
    add, thread = executor_with
    node = add("short_lived_clients")
    thread.start()
    for _ in range(200):
        OptimizeGaitClient(node, "nobody_serves_this_action").destroy()
    time.sleep(0.2)  # an executor cycle that began with the last client has ended
    assert thread.is_alive()
