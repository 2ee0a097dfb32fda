"""ROS 2 node serving stored optimal walking patterns to clients and to a joint controller.

Services:

- ``get_pattern`` (heeltoe_msgs/GetPattern): the pattern of an objective at a speed (m/s).
  Only realisable patterns (every realisability check passed, see
  heeltoe_optimizer.realisability) are served unless the request sets
  ``allow_unrealisable``; a refusal names the nearest unrealisable pattern's failed checks.
- ``list_patterns`` (heeltoe_msgs/ListPatterns): summaries, optionally of one objective,
  with the checks each pattern passed and failed, and every stored Pareto front.

A ``get_pattern`` request with a ``selection`` is answered from the stored Pareto fronts
at the requested speed (matched within ``exact_speed_tolerance``; no nearest-speed
fallback, a front is one speed's trade-off): ``least_energy`` is the member
with the least energy among those with a margin of at least ``min_margin``,
``largest_margin`` the one with the largest margin among those with an energy of at
most ``max_energy``, both among realisable members unless ``allow_unrealisable``
(PatternStore.select_front_member).

Between-speeds policy: **nearest stored pattern**. A request whose speed matches a
stored one within ``exact_speed_tolerance`` (m/s) gets that pattern with
``exact=true``; a speed between the slowest and the fastest stored speed of the
objective gets the stored pattern nearest in speed (ties: the slower) with
``exact=false`` and a message naming the speed served. Why not interpolate the gait
parameters and re-plan: a stored pattern is the optimiser's answer, planned and scored
by the dynamics (feasible, its energy and ZMP margin known); the parameters of two
optima need not interpolate to a feasible, let alone optimal, gait, and checking one
would need the planner and the dynamics inside a request. Serving the nearest known
pattern is honest and fast; a finer speed grid in the store is the remedy for a
coarse one. A speed outside the stored range is refused, naming the range.

Handing a pattern to a controller (``controller_output``): ``none``; ``once``
(default): each successful ``get_pattern`` also publishes ``served_cycles`` cycles of
the pattern as trajectory_msgs/JointTrajectory on ``controller_topic``, ending at rest
(see ``heeltoe_optimizer.controller_trajectory`` for the stop point and why);
``stream``: from ``stream_lead`` s after the request, publishes at ``stream_rate`` Hz
overlapping chunks of ``stream_horizon`` s, each on the same time grid and each ending
at rest, until the next request replaces the pattern or the node stops. Positions,
velocities and accelerations only: no effort field.

Errors (unknown objective, NaN speed, speed outside the stored range, an empty store,
a store made for another robot model) are answered with ``success=false`` and the
reason; the node keeps serving. A store file that is missing or not a heeltoe store
at start-up stops the node with exit code 2 and a one-line reason: a server without
its store has nothing to serve, and a loud start-up failure is easier to notice than
errors on every request. A *foreign* store (another robot's fingerprint) is a
configuration error of the same kind but is answered per request, so a client learns
why (the message names both fingerprints).

Parameters and their defaults: config/pattern_server.yaml.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from trajectory_msgs.msg import JointTrajectory

from heeltoe_msgs.msg import FrontSummary as FrontSummaryMsg
from heeltoe_msgs.msg import GaitMetrics, GaitPattern
from heeltoe_msgs.msg import GaitParameters as GaitParametersMsg
from heeltoe_msgs.msg import PatternSummary as PatternSummaryMsg
from heeltoe_msgs.srv import GetPattern, ListPatterns
from heeltoe_optimizer.controller_trajectory import (
    ControllerTrajectoryError,
    JointCycle,
    controller_rejection,
    sender_problems,
    served_trajectory,
    stream_chunk,
)
from heeltoe_optimizer.pattern_store import (
    FRONT_OBJECTIVE,
    FRONT_SELECTIONS,
    OBJECTIVES,
    ForeignStoreError,
    PatternNotFoundError,
    PatternStore,
    PatternStoreError,
    StoredPattern,
)
from heeltoe_planner.gait_parameters import GaitParameters
from heeltoe_planner.messages import samples_to_message
from heeltoe_planner.node_main import run_node
from heeltoe_planner.node_parameters import declare_from_yaml
from heeltoe_planner.robot_model import JOINT_NAMES, RobotModelError, load_robot_model

CONTROLLER_OUTPUTS = ("none", "once", "stream")

CONTROLLER_QOS = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
"""What joint_trajectory_controller's ``~/joint_trajectory`` subscription expects (reliable, volatile)."""

SAMPLE_ARRAYS = ("time", "q", "qd", "qdd", "phase")
"""Arrays a stored pattern needs to be served."""


class ServeError(Exception):
    """A request that cannot be served; the message is the client's answer."""


@dataclasses.dataclass(frozen=True)
class ServedPattern:
    """What a successful look-up found: the stored pattern and whether its speed was the one asked for."""

    pattern: StoredPattern
    exact: bool
    message: str


def gait_parameters_message(pattern: StoredPattern) -> GaitParametersMsg:
    """The stored parameters (GaitParameters field names, SI) as a message; speed from the key."""
    message = GaitParametersMsg()
    for field in dataclasses.fields(GaitParameters):
        if field.name in pattern.parameters:
            setattr(message, field.name, float(pattern.parameters[field.name]))
    message.speed = float(pattern.speed)
    return message


def metrics_message(pattern: StoredPattern) -> GaitMetrics:
    """The stored metrics (margin mm -> m) with per-joint peaks in JOINT_NAMES order (0 if absent)."""
    metrics = pattern.metrics
    return GaitMetrics(
        energy_per_metre=float(metrics.energy_per_metre),
        stability_margin=float(metrics.stability_margin_mm) / 1000.0,
        feasible=bool(metrics.feasible),
        infeasibility_reasons=list(metrics.reasons),
        joint_names=list(JOINT_NAMES),
        peak_torque=[float(metrics.peak_torque.get(name, 0.0)) for name in JOINT_NAMES],
        peak_power=[float(metrics.peak_power.get(name, 0.0)) for name in JOINT_NAMES],
        double_support_split=pattern.provenance.double_support_split,
        realisable=bool(metrics.realisable),
        checks_passed=list(metrics.checks_passed),
        realisability_reasons=unrealisable_reasons(pattern),
    )


def unrealisable_reasons(pattern: StoredPattern) -> list[str]:
    """Why a stored pattern is not realisable: each failed check, or that it was never checked."""
    if pattern.metrics.realisable:
        return []
    failed = [f"{check['kind']}: {check['detail']}" for check in pattern.metrics.checks if not check["passed"]]
    return failed or ["never checked for realisability (stored before the checks existed): evaluate and store it "
                      "again"]


def pattern_message(pattern: StoredPattern) -> GaitPattern:
    """A stored pattern as heeltoe_msgs/GaitPattern; ServeError if it lacks its samples."""
    missing = [name for name in SAMPLE_ARRAYS if name not in pattern.arrays]
    if missing:
        raise ServeError(f"stored pattern {pattern.id} lacks arrays {', '.join(missing)}")
    arrays = pattern.arrays
    message = samples_to_message(arrays["time"], arrays["q"], arrays["qd"], arrays["qdd"], arrays["phase"],
                                 pattern.model_fingerprint, gait_parameters_message(pattern), pattern.objective)
    message.metrics = metrics_message(pattern)
    return message


REQUEST_QUEUE_QOS = QoSProfile(history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE)
"""Every request is queued until answered: the default service QoS keeps only the last 10,
so a controller's burst (e.g. 100 requests per second) would lose requests silently.
Clients that send bursts should use it for their response queue too."""

MESSAGE_CACHE_SIZE = 64
"""Built pattern messages kept for reuse (each about 150 kB)."""


class PatternServerNode(Node):
    def __init__(self) -> None:
        super().__init__("pattern_server_node")
        settings = declare_from_yaml(self, "heeltoe_optimizer", "pattern_server.yaml")
        self.model = load_robot_model(settings["urdf_path"] or None)
        self.exact_tolerance = float(settings["exact_speed_tolerance"])
        self.controller_output = str(settings["controller_output"])
        self.served_cycles = int(settings["served_cycles"])
        self.stop_duration = float(settings["stop_duration"])
        self.stream_period = 1.0 / float(settings["stream_rate"]) if float(settings["stream_rate"]) > 0 else 0.0
        self.stream_horizon = float(settings["stream_horizon"])
        self.stream_lead = float(settings["stream_lead"])
        self._check_settings()
        self.store_path = Path(str(settings["store_path"]))
        self.store: PatternStore | None = None
        self.store_problem = ""
        self.message_cache: dict[tuple[int, str], GaitPattern] = {}
        if not self.store_path.is_file():
            raise PatternStoreError(f"{self.store_path}: no pattern store file")
        try:
            # Every callback of this node is in its default, mutually exclusive group: the
            # store is used by one thread at a time, whichever executor thread that is.
            self.store = PatternStore(self.store_path, self.model.fingerprint, create=False, any_thread=True)
        except ForeignStoreError as error:
            self.store_problem = f"foreign pattern store: {error}"
            self.get_logger().error(self.store_problem)
        self.controller_publisher = self.create_publisher(
            JointTrajectory, str(settings["controller_topic"]), CONTROLLER_QOS)
        self.streamed: JointCycle | None = None
        self.stream_start_ns = 0
        self.stream_chunk = 0
        self.stream_timer = None
        if self.controller_output == "stream":
            self.stream_timer = self.create_timer(self.stream_period, self.publish_stream_chunk)
        self.create_service(GetPattern, "get_pattern", self.handle_get_pattern, qos_profile=REQUEST_QUEUE_QOS)
        self.create_service(ListPatterns, "list_patterns", self.handle_list_patterns, qos_profile=REQUEST_QUEUE_QOS)
        self.get_logger().info(f"serving {self.store_path} for robot '{self.model.name}' "
                               f"({self.model.fingerprint[:12]}), controller output '{self.controller_output}'")

    def _check_settings(self) -> None:
        if self.controller_output not in CONTROLLER_OUTPUTS:
            raise ValueError(f"controller_output must be one of {CONTROLLER_OUTPUTS}, is '{self.controller_output}'")
        if not (self.exact_tolerance >= 0.0):
            raise ValueError(f"exact_speed_tolerance must be >= 0 m/s, is {self.exact_tolerance}")
        if self.served_cycles < 1:
            raise ValueError(f"served_cycles must be >= 1, is {self.served_cycles}")
        if not (self.stop_duration > 0.0):
            raise ValueError(f"stop_duration must be > 0 s, is {self.stop_duration}")
        if self.controller_output == "stream" and not (0.0 < self.stream_period < self.stream_horizon):
            raise ValueError("stream_horizon must exceed one stream period (1 / stream_rate), "
                             f"is {self.stream_horizon} s with a period of {self.stream_period} s")
        if not (self.stream_lead >= 0.0):
            raise ValueError(f"stream_lead must be >= 0 s, is {self.stream_lead}")

    def open_store(self) -> PatternStore:
        if self.store is None:
            raise ServeError(self.store_problem)
        return self.store

    def find(self, objective: str, speed: float, allow_unrealisable: bool = False) -> ServedPattern:
        """The pattern for ``(objective, speed)`` by the nearest-stored policy among the
        realisable patterns (among all with ``allow_unrealisable``); ServeError if none."""
        if objective not in OBJECTIVES:
            raise ServeError(f"unknown objective '{objective}'; expected one of {', '.join(OBJECTIVES)}")
        if not math.isfinite(speed):
            raise ServeError(f"speed must be a finite number of m/s, is {speed}")
        store = self.open_store()
        span = store.speed_range(objective)
        if span is None:
            held = sorted({summary.objective for summary in store.list()})
            if not held:
                raise ServeError(f"the pattern store {self.store_path} is empty")
            raise ServeError(f"the store holds no {objective} patterns (only {', '.join(held)})")
        low, high = span
        if not (low - self.exact_tolerance <= speed <= high + self.exact_tolerance):
            raise ServeError(f"speed {speed:g} m/s is outside the stored {objective} range {low:g}..{high:g} m/s")
        nearest = store.nearest(objective, speed)
        pattern = nearest
        note = "" if nearest.metrics.realisable else (
            f"the {objective} pattern at {nearest.speed:g} m/s is not realisable: "
            + "; ".join(unrealisable_reasons(nearest)))
        if not allow_unrealisable and not nearest.metrics.realisable:
            try:
                pattern = store.nearest(objective, speed, realisable_only=True)
            except PatternNotFoundError:
                raise ServeError(f"no realisable {objective} pattern stored; {note} (set allow_unrealisable to "
                                 "fetch it anyway)") from None
        elif note:
            note = f"serving an unrealisable pattern as asked: {note}"
        if abs(pattern.speed - speed) <= self.exact_tolerance:
            return ServedPattern(pattern, True, note)
        return ServedPattern(pattern, False, f"no {'' if allow_unrealisable else 'realisable '}{objective} pattern "
                                             f"stored at {speed:g} m/s; serving the nearest stored one, at "
                                             f"{pattern.speed:g} m/s" + (f" ({note})" if note else ""))

    def select_from_fronts(self, request: GetPattern.Request) -> StoredPattern:
        """The front member a selection request asks for (see the module docstring); ServeError if none."""
        if request.selection not in FRONT_SELECTIONS:
            raise ServeError(f"unknown selection '{request.selection}'; expected one of {', '.join(FRONT_SELECTIONS)}")
        for name in ("speed", "min_margin", "max_energy"):
            if not math.isfinite(getattr(request, name)):
                raise ServeError(f"{name} must be a finite number, is {getattr(request, name)}")
        store = self.open_store()
        speeds = sorted({front.speed for front in store.fronts()})
        if not speeds:
            raise ServeError(f"the pattern store {self.store_path} holds no Pareto fronts")
        nearest = min(speeds, key=lambda speed: (abs(speed - request.speed), speed))
        if abs(nearest - request.speed) > self.exact_tolerance:
            raise ServeError(f"no Pareto front stored at {request.speed:g} m/s (fronts at "
                             f"{', '.join(f'{v:g}' for v in speeds)} m/s)")
        return store.select_front_member(nearest, request.selection, min_margin_mm=1000.0 * request.min_margin,
                                         max_energy=request.max_energy if request.max_energy > 0.0 else math.inf,
                                         realisable_only=not request.allow_unrealisable)

    def message_of(self, pattern: StoredPattern) -> GaitPattern:
        """The pattern's message, built once per stored content (id and checksum) and reused.

        Building the ~1000 trajectory points costs more than serving them; a stored
        pattern never changes (a replacement gets a new id), so its message is cached.
        """
        key = (pattern.id, pattern.checksum)
        message = self.message_cache.get(key)
        if message is None:
            if len(self.message_cache) >= MESSAGE_CACHE_SIZE:
                self.message_cache.pop(next(iter(self.message_cache)))
            message = self.message_cache[key] = pattern_message(pattern)
        return message

    def handle_get_pattern(self, request: GetPattern.Request, response: GetPattern.Response) -> GetPattern.Response:
        try:
            if request.selection:
                member = self.select_from_fronts(request)
                served = ServedPattern(member, True, f"front {member.front_id} member {member.front_member}")
                response.front_id = member.front_id
            else:
                served = self.find(request.objective, request.speed, request.allow_unrealisable)
            response.pattern = self.message_of(served.pattern)
            self.hand_to_controller(served.pattern)
        except (ServeError, ControllerTrajectoryError) as error:
            response.success, response.message = False, str(error)
            return response
        except PatternStoreError as error:
            response.success, response.message = False, f"pattern store error: {error}"
            return response
        except Exception as error:  # a bug must not take the server down
            self.get_logger().error(f"get_pattern failed unexpectedly: {error!r}")
            response.success, response.message = False, f"internal error: {error!r}"
            return response
        response.success, response.exact, response.message = True, served.exact, served.message
        return response

    def handle_list_patterns(self, request: ListPatterns.Request,
                             response: ListPatterns.Response) -> ListPatterns.Response:
        objective = request.objective or None
        if objective is not None and objective not in (*OBJECTIVES, FRONT_OBJECTIVE):
            response.success = False
            response.message = (f"unknown objective '{objective}'; expected one of "
                                f"{', '.join((*OBJECTIVES, FRONT_OBJECTIVE))} or ''")
            return response
        try:
            summaries = self.open_store().list(objective)
            fronts = self.open_store().fronts()
        except ServeError as error:
            response.success, response.message = False, str(error)
            return response
        except PatternStoreError as error:
            response.success, response.message = False, f"pattern store error: {error}"
            return response
        except Exception as error:  # a bug (or a locked database) must not take the server down
            self.get_logger().error(f"list_patterns failed unexpectedly: {error!r}")
            response.success, response.message = False, f"internal error: {error!r}"
            return response
        response.patterns = [
            PatternSummaryMsg(id=summary.id, objective=summary.objective, speed=float(summary.speed),
                              energy_per_metre=float(summary.energy_per_metre),
                              stability_margin=float(summary.stability_margin_mm) / 1000.0,
                              created=summary.created_utc, realisable=summary.realisable,
                              checks_passed=list(summary.checks_passed), checks_failed=list(summary.checks_failed),
                              front_id=summary.front_id or 0, front_member=summary.front_member or 0)
            for summary in summaries]
        response.fronts = [
            FrontSummaryMsg(id=front.id, speed=front.speed, seed=front.seed, member_count=front.member_count,
                            hypervolume=front.hypervolume / 1000.0,
                            reference_energy=float(front.reference["energy_per_metre"]),
                            reference_margin=float(front.reference["stability_margin_mm"]) / 1000.0,
                            created=front.created_utc)
            for front in fronts]
        response.success = True
        response.message = "" if summaries else f"the pattern store {self.store_path} holds no such patterns"
        return response

    def hand_to_controller(self, pattern: StoredPattern) -> None:
        """Publish (``once``) or start streaming (``stream``) the served pattern's joints."""
        if self.controller_output == "none":
            return
        arrays = pattern.arrays
        cycle = JointCycle.from_arrays(arrays["time"], arrays["q"], arrays["qd"], arrays["qdd"])
        if self.controller_output == "once":
            self.publish_checked(served_trajectory(cycle, self.served_cycles, self.stop_duration))
            return
        self.streamed = cycle
        self.stream_chunk = 0
        self.stream_start_ns = self.get_clock().now().nanoseconds + round(self.stream_lead * 1e9)
        self.publish_stream_chunk()
        self.stream_timer.reset()

    def publish_stream_chunk(self) -> None:
        if self.streamed is None:
            return
        chunk = stream_chunk(self.streamed, self.stream_chunk, self.stream_period, self.stream_horizon,
                             self.stop_duration, self.stream_start_ns)
        self.stream_chunk += 1
        try:
            self.publish_checked(chunk)
        except ControllerTrajectoryError as error:
            self.get_logger().error(f"stream stopped: {error}")
            self.streamed = None

    def publish_checked(self, trajectory: JointTrajectory) -> None:
        """Publish only what a controller accepts and what is safe to send."""
        reason = controller_rejection(trajectory) or sender_problems(trajectory)
        if reason:
            raise ControllerTrajectoryError(f"the served trajectory would be unsafe or rejected: {reason}")
        self.controller_publisher.publish(trajectory)

    def destroy_node(self) -> None:
        if self.store is not None:
            self.store.close()
        super().destroy_node()


def main(args: list[str] | None = None) -> int:
    return run_node("pattern_server_node", PatternServerNode, args, (RobotModelError, PatternStoreError, ValueError))


if __name__ == "__main__":
    raise SystemExit(main())
