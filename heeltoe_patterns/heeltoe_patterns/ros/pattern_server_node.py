"""ROS 2 node serving stored optimal walking patterns to clients and to a joint controller.

Services:

- ``get_pattern`` (heeltoe_msgs/GetPattern): the pattern of an objective at a speed (m/s),
  its samples in the pattern's two JointTrajectory or, with ``packed``, as the compact
  arrays of the response's ``samples`` (heeltoe_planner.ros.messages.unpacked_pattern turns
  one into the other).  rclpy converts the packed form by copying bytes, the trajectories
  point object by point object: for a 640-sample cycle, under a millisecond against tens of
  milliseconds on each side (bench/bench_server.py).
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
(default): each successful ``get_pattern`` also publishes the pattern's complete walk
(heeltoe_planner.walk: from standing, ``served_cycles`` cycles, back to standing,
planned from the stored parameters) as trajectory_msgs/JointTrajectory on
``controller_topic``, from rest to rest, serialised once per pattern and then published as
those bytes; ``stream``: from ``stream_lead`` s after the
request, publishes at ``stream_rate`` Hz chunks of the same walk, each from its time
to the walk's end on one time grid (see ``heeltoe_patterns.controller_trajectory``),
until the walk ends, the next request replaces it or the node stops. Positions,
velocities and accelerations only: no effort field.

Only patterns whose complete walk passed the MuJoCo physics check (the verdict the
store keeps in the pattern's metrics, heeltoe_optimizer.walk_check) are served, unless
the request sets ``allow_unverified``; a refusal names the verdict's reason.  A front
selection skips members that have not passed and, if that leaves none, names each
skipped member's reason.  ``list_patterns`` gives each pattern's verdict.

Errors (unknown objective, NaN speed, speed outside the stored range, an empty store,
a store made for another robot model) are answered with ``success=false`` and the
reason; the node keeps serving. A store file that is missing or not a heeltoe store
at start-up stops the node with exit code 2 and a one-line reason: a server without
its store has nothing to serve, and a loud start-up failure is easier to notice than
errors on every request. A *foreign* store (another robot's fingerprint) is a
configuration error of the same kind but is answered per request, so a client learns
why (the message names both fingerprints).

Overload: the request queue of each service is bounded (``request_queue_depth``,
KEEP_LAST: beyond it DDS drops the oldest requests), and a request is answered at once
with ``success=false`` and the reason, without any look-up, when it waited in the queue
longer than ``request_deadline`` s (the time is the reception stamp DDS gives each
request).  A request that waited longer than ``request_abandon_after`` s, or longer
than ``request_deadline`` s when no client of the service is left in the ROS graph, is
dropped without an answer: its client has gone or given up, and rmw_fastrtps waits up
to 100 ms for a departed client's reader before it gives up on each response, which is
what kept the server busy for minutes after its clients left.  A fresh request is never
dropped for a missing client: this node may not have discovered a new client yet when
that client's first requests arrive.  So after an overload the queue drains
at the rate of refusals, not of look-ups.

A store this process cannot write (read-only filesystem or file) is served read-only.

Parameters: PARAMETERS below; defaults in config/pattern_server.yaml.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable
from pathlib import Path

from rclpy.node import Node
from trajectory_msgs.msg import JointTrajectory

from heeltoe_msgs.msg import FrontSummary as FrontSummaryMsg
from heeltoe_msgs.msg import GaitParameters as GaitParametersMsg
from heeltoe_msgs.msg import GaitPattern, SampledCycle
from heeltoe_msgs.msg import PatternSummary as PatternSummaryMsg
from heeltoe_msgs.srv import GetPattern, ListPatterns
from heeltoe_patterns.controller_trajectory import (
    ControllerTrajectoryError,
    JointWalk,
    SerialisedStream,
    controller_rejection,
    sender_problems,
    serialised_trajectory,
    walk_trajectory,
)
from heeltoe_patterns.pattern_store import (
    FRONT_OBJECTIVE,
    FRONT_SELECTIONS,
    OBJECTIVES,
    ForeignStoreError,
    PatternNotFoundError,
    PatternStore,
    PatternStoreError,
    StoredPattern,
)
from heeltoe_patterns.ros.metrics_message import metrics_message
from heeltoe_planner.errors import GaitPlanningError, quoted
from heeltoe_planner.gait_parameters import GaitParameters, gait_parameters_of
from heeltoe_planner.robot_model import RobotModel, RobotModelError, load_robot_model
from heeltoe_planner.ros.messages import samples_to_message, samples_to_sampled_message
from heeltoe_planner.walk import WalkParameters, plan_walk
from heeltoe_ros.choices import Choice
from heeltoe_ros.node_main import run_node
from heeltoe_ros.node_parameters import NodeSettings, ParameterSpec
from heeltoe_ros.qos import CONTROLLER_QOS, request_queue_qos
from heeltoe_ros.timed_services import ReceptionTimedService


class ControllerOutput(Choice):
    """How a served pattern is handed to the controller (``controller_output``; see the module docstring)."""

    NONE = "none"
    ONCE = "once"
    """Each served pattern's complete walk published as one JointTrajectory."""
    STREAM = "stream"
    """The walk published in chunks at ``stream_rate``."""


CONTROLLER_OUTPUTS: tuple[ControllerOutput, ...] = tuple(ControllerOutput)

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


def served_walk(pattern: StoredPattern, cycles: int, model: RobotModel) -> JointWalk:
    """The complete walk (``cycles`` cycles) of a stored pattern's parameters, speed from the key."""
    try:
        params = gait_parameters_of({**pattern.parameters, "speed": pattern.speed})
        walk = plan_walk(params, model, WalkParameters(cycles=cycles))
    except GaitPlanningError as error:
        raise ServeError(f"stored pattern {pattern.id} has no complete walk: {error}") from None
    return JointWalk.from_arrays(walk.time, walk.q, walk.qd, walk.qdd)


def unverified_message(pattern: StoredPattern) -> str:
    """Why a pattern is not served without ``allow_unverified``."""
    physics = pattern.metrics.physics
    why = "was never checked" if physics is None else f"failed: {physics.get('reason') or 'not realisable'}"
    return (f"stored pattern {pattern.id} ({pattern.objective} at {pattern.speed:g} m/s) has not passed the "
            f"physics check of its complete walk ({why}); set allow_unverified to serve it anyway")


def pattern_message(pattern: StoredPattern, packed: bool) -> tuple[GaitPattern, SampledCycle]:
    """A stored pattern as heeltoe_msgs/GaitPattern and, ``packed``, its samples as a SampledCycle
    (the GaitPattern's trajectories and foot phases then empty; else the SampledCycle is);
    ServeError if it lacks its samples."""
    missing = [name for name in SAMPLE_ARRAYS if name not in pattern.arrays]
    if missing:
        raise ServeError(f"stored pattern {pattern.id} lacks arrays {', '.join(missing)}")
    times, q, qd, qdd, phase = (pattern.arrays[name] for name in SAMPLE_ARRAYS)
    parameters = gait_parameters_message(pattern)
    if packed:
        message = GaitPattern(parameters=parameters, robot_model_fingerprint=pattern.model_fingerprint,
                              objective=pattern.objective)
        packed_samples = samples_to_sampled_message(times, q, qd, qdd, phase, pattern.model_fingerprint)
    else:
        message = samples_to_message(times, q, qd, qdd, phase, pattern.model_fingerprint, parameters,
                                     pattern.objective)
        packed_samples = SampledCycle()
    message.metrics = metrics_message(pattern.metrics, pattern.provenance.double_support_split)
    return message, packed_samples


MESSAGE_CACHE_SIZE = 64
"""Built pattern messages, answers and controller walks kept for reuse (each about 150-500 kB)."""

SERVE, REFUSE, DROP = "serve", "refuse", "drop"
"""What becomes of a waiting request (stale_request_decision)."""


def stale_request_decision(waited: float, deadline: float, abandon_after: float, service: str,
                           count_clients: Callable[[], int]) -> tuple[str, str]:
    """``(SERVE, '')``, ``(REFUSE, reason)`` (answer at once with the reason) or ``(DROP, reason)``
    (no answer: its client has gone or surely given up) for a request that waited ``waited`` s.

    ``deadline``, ``abandon_after``: s, 0 meaning never.  ``count_clients()``: the clients of the
    service in the ROS graph, asked only for a request past its deadline: a fresh request's
    client may not be discovered by this node yet although its requests have arrived.
    """
    if waited > abandon_after > 0.0:
        return DROP, (f"dropped unanswered: the request waited {waited:.2f} s, more than request_abandon_after "
                      f"{abandon_after:g} s (its client has given up)")
    if not waited > deadline > 0.0:
        return SERVE, ""
    if count_clients() == 0:
        return DROP, f"dropped unanswered: no client of {service} is left"
    return REFUSE, (f"dropped: the request waited {waited:.2f} s in the server's queue, more than "
                    f"request_deadline {deadline:g} s (the server is overloaded)")


PARAMETERS = (
    ParameterSpec("urdf_path", str, "robot URDF file; empty: the SURENA III planar URDF shipped with heeltoe_planner"),
    ParameterSpec("store_path", str, "the pattern store (heeltoe_patterns.pattern_store); missing: exit 2"),
    ParameterSpec("exact_speed_tolerance", float, "m/s: a stored speed this close to the request counts as exact",
                  minimum=0.0, maximum=1.0, read_only=False),
    ParameterSpec("controller_output", str, "what a served pattern is handed to the controller as",
                  choices=CONTROLLER_OUTPUTS),
    ParameterSpec("controller_topic", str, "trajectory_msgs/JointTrajectory topic of ros2_control's JTC"),
    ParameterSpec("served_cycles", int, "whole cycles of the served complete walk, between its start from "
                  "standing and its stop to standing", minimum=1, maximum=100, read_only=False),
    ParameterSpec("stream_rate", float, "Hz: chunks per second in 'stream' mode", above=0.0),
    ParameterSpec("stream_lead", float, "s from a request to its stream's first sample", minimum=0.0, maximum=10.0,
                  read_only=False),
    ParameterSpec("answer_cache", bool, "reuse a repeated get_pattern request's answer while the store is "
                  "unchanged (false: look up, verify and build every answer; for benchmarks)"),
    ParameterSpec("request_queue_depth", int, "requests each service queues (KEEP_LAST); beyond it DDS drops the "
                  "oldest", minimum=1, maximum=100_000),
    ParameterSpec("request_deadline", float, "s a request may wait in the queue before it is refused at once "
                  "(0: never)", minimum=0.0, maximum=3600.0, read_only=False),
    ParameterSpec("request_abandon_after", float, "s after which a waiting request is dropped unanswered, its "
                  "client having given up (0: never)", minimum=0.0, maximum=3600.0, read_only=False),
)


@dataclasses.dataclass(frozen=True)
class ServerSettings:
    """What the pattern server reads, built from its declared parameters (SI units)."""

    urdf_path: str
    store_path: str
    exact_speed_tolerance: float
    controller_output: ControllerOutput
    controller_topic: str
    served_cycles: int
    stream_rate: float
    stream_lead: float
    answer_cache: bool
    request_queue_depth: int
    request_deadline: float
    request_abandon_after: float

    @property
    def stream_period(self) -> float:
        return 1.0 / self.stream_rate

    @classmethod
    def from_parameters(cls, values) -> ServerSettings:  # values checked against the declared choices
        return cls(**{**values, "controller_output": ControllerOutput(values["controller_output"])})


class PatternServerNode(Node):
    def __init__(self, node_name: str = "pattern_server_node", **node_options) -> None:
        """``node_options``: rclpy Node keywords (``context``, ``parameter_overrides``: in-process tests)."""
        super().__init__(node_name, **node_options)
        self.parameters = NodeSettings(self, "heeltoe_patterns", "pattern_server.yaml", PARAMETERS,
                                       ServerSettings.from_parameters)
        settings = self.parameters.current
        self.model = load_robot_model(settings.urdf_path or None)
        self.controller_output = settings.controller_output
        self.store_path = Path(settings.store_path)
        self.dropped = 0
        self.store: PatternStore | None = None
        self.store_problem = ""
        self.message_cache: dict[tuple[int, str, bool], tuple[GaitPattern, SampledCycle]] = {}
        self.answer_cache: dict[tuple, tuple[GetPattern.Response, StoredPattern]] = {}
        """Successful get_pattern answers by request (and the settings they depend on); valid
        while the store's content_version is ``answers_version``."""
        self.answers_version: tuple[int, int] | None = None
        self.controller_cache: dict[tuple, bytes | SerialisedStream] = {}
        """``once``: the complete walk's JointTrajectory, serialised; ``stream``: the walk's chunks."""
        if not self.store_path.is_file():
            raise PatternStoreError(f"{self.store_path}: no pattern store file")
        try:
            # Every callback of this node is in its default, mutually exclusive group: the
            # store is used by one thread at a time, whichever executor thread that is.
            self.store = PatternStore(self.store_path, self.model.fingerprint, create=False, any_thread=True)
            if self.store.read_only:
                self.get_logger().warning(f"{self.store_path} is not writable by this process: served read-only")
        except ForeignStoreError as error:
            self.store_problem = f"foreign pattern store: {error}"
            self.get_logger().error(self.store_problem)
        self.controller_publisher = self.create_publisher(
            JointTrajectory, settings.controller_topic, CONTROLLER_QOS)
        self.streamed: SerialisedStream | None = None
        self.stream_start_ns = 0
        self.stream_chunk = 0
        self.stream_timer = None
        if self.controller_output == ControllerOutput.STREAM:
            self.stream_timer = self.create_timer(settings.stream_period, self.publish_stream_chunk)
        self.get_pattern_service = self.create_timed_service(GetPattern, "get_pattern", self.handle_get_pattern)
        self.list_patterns_service = self.create_timed_service(ListPatterns, "list_patterns",
                                                               self.handle_list_patterns)
        self.get_logger().info(f"serving {self.store_path} for robot '{self.model.name}' "
                               f"({self.model.fingerprint[:12]}), controller output '{self.controller_output}'")

    def create_timed_service(self, service_type, name: str, callback) -> ReceptionTimedService:
        return ReceptionTimedService.adopt(self.create_service(
            service_type, name, callback, qos_profile=request_queue_qos(self.parameters.current.request_queue_depth)))

    def stale_request(self, service: ReceptionTimedService, request, response) -> str:
        """'' for a request worth serving, else why it is dropped: refused at once with that reason,
        or, if its client has gone or surely given up, not answered at all."""
        limits = self.parameters.current
        received = service.received_ns(request)
        waited = (time.time_ns() - received) / 1e9 if received else 0.0
        decision, reason = stale_request_decision(waited, limits.request_deadline, limits.request_abandon_after,
                                                  service.srv_name, lambda: self.count_clients(service.srv_name))
        if decision == SERVE:
            return ""
        if decision == DROP:
            service.unanswered.add(id(response))
        self.dropped += 1
        if self.dropped == 1 or self.dropped % 100 == 0:
            self.get_logger().warning(f"{self.dropped} request(s) dropped so far; latest: {reason}")
        return reason

    def open_store(self) -> PatternStore:
        if self.store is None:
            raise ServeError(self.store_problem)
        return self.store

    def find(self, objective: str, speed: float, allow_unrealisable: bool = False) -> ServedPattern:
        """The pattern for ``(objective, speed)`` by the nearest-stored policy among the
        realisable patterns (among all with ``allow_unrealisable``); ServeError if none."""
        if objective not in OBJECTIVES:
            raise ServeError(f"unknown objective {quoted(objective)}; expected one of {', '.join(OBJECTIVES)}")
        if not math.isfinite(speed):
            raise ServeError(f"speed must be a finite number of m/s, is {speed}")
        store = self.open_store()
        tolerance = self.parameters.current.exact_speed_tolerance
        span = store.speed_range(objective)
        if span is None:
            held = sorted({summary.objective for summary in store.list()})
            if not held:
                raise ServeError(f"the pattern store {self.store_path} is empty")
            raise ServeError(f"the store holds no {objective} patterns (only {', '.join(held)})")
        low, high = span
        if not (low - tolerance <= speed <= high + tolerance):
            raise ServeError(f"speed {speed:g} m/s is outside the stored {objective} range {low:g}..{high:g} m/s")
        nearest = store.nearest(objective, speed)
        pattern = nearest
        note = "" if nearest.metrics.realisable else (
            f"the {objective} pattern at {nearest.speed:g} m/s is not realisable: "
            + "; ".join(nearest.metrics.realisability_reasons))
        if not allow_unrealisable and not nearest.metrics.realisable:
            try:
                pattern = store.nearest(objective, speed, realisable_only=True)
            except PatternNotFoundError:
                raise ServeError(f"no realisable {objective} pattern stored; {note} (set allow_unrealisable to "
                                 "fetch it anyway)") from None
        elif note:
            note = f"serving an unrealisable pattern as asked: {note}"
        if abs(pattern.speed - speed) <= tolerance:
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
        if abs(nearest - request.speed) > self.parameters.current.exact_speed_tolerance:
            raise ServeError(f"no Pareto front stored at {request.speed:g} m/s (fronts at "
                             f"{', '.join(f'{v:g}' for v in speeds)} m/s)")
        return store.select_front_member(nearest, request.selection, min_margin_mm=1000.0 * request.min_margin,
                                         max_energy=request.max_energy if request.max_energy > 0.0 else math.inf,
                                         realisable_only=not request.allow_unrealisable,
                                         verified_only=not request.allow_unverified)

    def message_of(self, pattern: StoredPattern, packed: bool) -> tuple[GaitPattern, SampledCycle]:
        """The pattern's messages (``pattern_message``), built once per stored content (id and
        checksum) and form, and reused.

        Building the ~1000 trajectory points costs more than serving them; a stored
        pattern never changes (a replacement gets a new id), so its message is cached.
        """
        key = (pattern.id, pattern.checksum, packed)
        messages = self.message_cache.get(key)
        if messages is None:
            messages = pattern_message(pattern, packed)
            self.remember(self.message_cache, key, messages)
        return messages

    def cached_answer(self, request: GetPattern.Request) -> tuple[tuple, tuple[GetPattern.Response, StoredPattern] | None]:
        """The request's cache key and its cached answer if the store has not changed since
        (any commit, by any process, empties the cache), else None."""
        settings = self.parameters.current
        key = (request.objective, request.speed, request.allow_unrealisable, request.allow_unverified,
               request.selection, request.min_margin, request.max_energy, request.packed,
               settings.exact_speed_tolerance)
        if self.store is None or not settings.answer_cache:
            return key, None
        version = self.store.content_version()
        if version != self.answers_version:
            self.answer_cache.clear()
            self.answers_version = version
        return key, self.answer_cache.get(key)

    def remember(self, cache: dict, key, value) -> None:
        """Keep ``value`` under ``key``, forgetting the oldest entry beyond MESSAGE_CACHE_SIZE."""
        if len(cache) >= MESSAGE_CACHE_SIZE:
            cache.pop(next(iter(cache)))
        cache[key] = value

    def handle_get_pattern(self, request: GetPattern.Request, response: GetPattern.Response) -> GetPattern.Response:
        """Answer a get_pattern request; a repeated request is answered with the same response
        object while the store is unchanged: rclpy converts it for each send, but the look-up,
        the checksum verification and the message building are done once."""
        response.message = self.stale_request(self.get_pattern_service, request, response)
        if response.message:
            return response
        try:
            key, cached = self.cached_answer(request)
            if cached is not None:
                self.hand_to_controller(cached[1])
                return cached[0]
            if request.selection:
                member = self.select_from_fronts(request)
                served = ServedPattern(member, True, f"front {member.front_id} member {member.front_member}")
                response.front_id = member.front_id
            else:
                served = self.find(request.objective, request.speed, request.allow_unrealisable)
            if not (request.allow_unverified or served.pattern.metrics.physics_passed):
                raise ServeError(unverified_message(served.pattern))
            response.pattern, response.samples = self.message_of(served.pattern, request.packed)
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
        if self.parameters.current.answer_cache:
            self.remember(self.answer_cache, key, (response, served.pattern))
        return response

    def handle_list_patterns(self, request: ListPatterns.Request,
                             response: ListPatterns.Response) -> ListPatterns.Response:
        response.message = self.stale_request(self.list_patterns_service, request, response)
        if response.message:
            return response
        objective = request.objective or None
        if objective is not None and objective not in (*OBJECTIVES, FRONT_OBJECTIVE):
            response.success = False
            response.message = (f"unknown objective {quoted(objective)}; expected one of "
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
                              front_id=summary.front_id or 0, front_member=summary.front_member or 0,
                              physics_checked=summary.physics_checked, physics_passed=summary.physics_passed,
                              physics_reason=summary.physics_reason)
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
        if self.controller_output == ControllerOutput.NONE:
            return
        settings = self.parameters.current
        key = (pattern.id, pattern.checksum, settings.served_cycles)
        if self.controller_output == ControllerOutput.ONCE:
            # rclpy converts a JointTrajectory point by point on each publish (tens of ms for a
            # complete walk); its serialised bytes are published as they are.
            serialised = self.controller_cache.get(key) if settings.answer_cache else None
            if not isinstance(serialised, bytes):
                trajectory = walk_trajectory(served_walk(pattern, settings.served_cycles, self.model))
                self.check_for_controller(trajectory)
                serialised = serialised_trajectory(trajectory)
                if settings.answer_cache:
                    self.remember(self.controller_cache, key, serialised)
            self.controller_publisher.publish(serialised)
            return
        stream_key = (*key, settings.stream_period)
        stream = self.controller_cache.get(stream_key) if settings.answer_cache else None
        if not isinstance(stream, SerialisedStream):  # each chunk serialised once per walk and period
            stream = SerialisedStream(served_walk(pattern, settings.served_cycles, self.model),
                                      settings.stream_period, self.check_for_controller)
            if settings.answer_cache:
                self.remember(self.controller_cache, stream_key, stream)
        self.streamed = stream
        self.stream_chunk = 0
        self.stream_start_ns = self.get_clock().now().nanoseconds + round(settings.stream_lead * 1e9)
        self.publish_stream_chunk()
        assert self.stream_timer is not None, "made in __init__ when controller_output is stream"
        self.stream_timer.reset()

    def publish_stream_chunk(self) -> None:
        if self.streamed is None:
            return
        try:
            chunk = self.streamed.chunk(self.stream_chunk, self.stream_start_ns)
            self.stream_chunk += 1
            if chunk is None:  # the walk has ended standing
                self.streamed = None
                return
            self.controller_publisher.publish(chunk)
        except ControllerTrajectoryError as error:
            self.get_logger().error(f"stream stopped: {error}")
            self.streamed = None

    @staticmethod
    def check_for_controller(trajectory: JointTrajectory) -> None:
        """ControllerTrajectoryError unless a controller accepts ``trajectory`` and it is safe to send."""
        reason = controller_rejection(trajectory) or sender_problems(trajectory)
        if reason:
            raise ControllerTrajectoryError(f"the served trajectory would be unsafe or rejected: {reason}")

    def destroy_node(self) -> None:
        if self.store is not None:
            self.store.close()
        super().destroy_node()


def main(args: list[str] | None = None) -> int:
    return run_node("pattern_server_node", PatternServerNode, args, (RobotModelError, PatternStoreError))


if __name__ == "__main__":
    raise SystemExit(main())
