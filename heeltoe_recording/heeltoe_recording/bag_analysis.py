"""Draw a recorded run's figures: Fig. 4-6 of the planned gait and Fig. 7-9 of its dynamics.

    bag_analysis RECORDING [--output-dir DIR] [--urdf URDF]

Reads the bag a ``recorder_node`` wrote (every file its metadata lists, via
``bag_reader``; types from the definitions stored in the bag), takes the last planned
cycle on ``/planned_gait`` and the samples the dynamics node published for it on
``/joint_states``, ``/{right,left}_foot_wrench``, ``/zmp`` and ``/zmp_kinematic``
(the last cycle-length run of each, checked by header stamp: the dynamics node stamps
sample k with its playback start plus t_k / playback_rate), and writes the
same figures a live run draws, with the plotting functions of
``heeltoe_planner.figures`` and ``heeltoe_dynamics.figures``. Foot wrenches arrive in
the ``{side}_sole`` frame and are turned back to world axes by the recorded foot pitch;
the support interval is recomputed from the recorded phases and coordinates.

Exit status 0 with the written paths on stdout; 1 with a one-line reason on stderr for
a missing, empty or incomplete recording.
"""

from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from rosbags.rosbag2 import ReaderError

from heeltoe_dynamics.dynamics import support_interval, wrench_in_world_frame
from heeltoe_dynamics.figures import (
    reaction_figure_from_arrays,
    save_figures,
    torque_figure_from_arrays,
    zmp_figure_from_arrays,
)
from heeltoe_dynamics.rigid_body import contact_kinematics
from heeltoe_planner.figures import sampled_cycle, write_figures
from heeltoe_planner.gait_parameters import GaitParameters
from heeltoe_planner.robot_model import SIDES, RobotModel, RobotModelError, load_robot_model
from heeltoe_planner.ros.messages import (
    PatternMessageError,
    SampledMotion,
    motion_from_message,
    parameters_from_message,
)
from heeltoe_recording.bag_metadata import BagMetadataError, listed_files
from heeltoe_recording.bag_reader import RecordedMessage, read_recording, recording_typestore
from heeltoe_recording.bag_recorder import unfinished_files

PLAN_TOPIC = "/planned_gait"
JOINT_STATES_TOPIC = "/joint_states"
WRENCH_TOPICS = tuple(f"/{side}_foot_wrench" for side in SIDES)
ZMP_TOPIC = "/zmp"
KINEMATIC_ZMP_TOPIC = "/zmp_kinematic"
STAMP_TOLERANCE = 1e-6
"""s: a sample's stamp, less the first sample's, must equal its planned time (scaled by the
playback rate) within this."""


class AnalysisError(Exception):
    """The recording cannot be analysed; the message says why."""


@dataclass(frozen=True)
class RecordedRun:
    """A recorded cycle as arrays: the planned ``motion`` (times s from the cycle start,
    q/qd/qdd Eq. 8, phases), its GaitParameters, and per sample ``tau (N, 6)`` N m,
    ``wrench (N, 2, 3)`` (Fx, Fz N, My N m about each sole point, world axes),
    ``zmp_reaction``, ``zmp_kinematic`` (N,) world x in m."""

    motion: SampledMotion
    params: GaitParameters
    tau: np.ndarray
    wrench: np.ndarray
    zmp_reaction: np.ndarray
    zmp_kinematic: np.ndarray


def _stamp_seconds(header) -> float:
    return header.stamp.sec + header.stamp.nanosec * 1e-9


def _samples_of_cycle(messages: list, topic: str, time: np.ndarray) -> list:
    """The last ``len(time)`` messages of ``topic``, checked to be the cycle's samples by stamp:
    their stamps are the cycle's times from its first sample on, at one playback rate."""
    count = time.shape[0]
    if len(messages) < count:
        raise AnalysisError(f"{topic}: {len(messages)} messages recorded for a cycle of {count} samples")
    chosen = messages[-count:]
    stamps = np.array([_stamp_seconds(message.header) for message in chosen])
    offsets, planned = stamps - stamps[0], time - time[0]
    rate = planned[-1] / offsets[-1] if offsets[-1] > 0 else 0.0
    if not (rate > 0 and np.allclose(offsets * rate, planned, rtol=0.0, atol=STAMP_TOLERANCE * max(rate, 1.0))):
        raise AnalysisError(f"{topic}: the last {count} messages are not stamped with the planned cycle's times")
    return chosen


def load_run(recording_dir: Path) -> RecordedRun:
    """Arrays of the last planned cycle of a recording and of the dynamics published for it."""
    if not recording_dir.is_dir():
        raise AnalysisError(f"{recording_dir}: no such recording folder")
    if not listed_files(recording_dir):
        hint = " (unfinished files found: run bag_salvage first)" if unfinished_files(recording_dir) else ""
        raise AnalysisError(f"{recording_dir}: no finished bag files{hint}")
    typestore = recording_typestore(recording_dir)
    wanted = (PLAN_TOPIC, JOINT_STATES_TOPIC, *WRENCH_TOPICS, ZMP_TOPIC, KINEMATIC_ZMP_TOPIC)
    by_topic: dict[str, list[RecordedMessage]] = {topic: [] for topic in wanted}
    for record in read_recording(recording_dir, wanted):
        by_topic[record.topic].append(record)
    if not by_topic[PLAN_TOPIC]:
        raise AnalysisError(f"{recording_dir}: no {PLAN_TOPIC} message recorded")
    decode = {topic: [typestore.deserialize_cdr(r.data, r.msgtype) for r in records]
              for topic, records in by_topic.items() if topic != PLAN_TOPIC}
    plan_record = by_topic[PLAN_TOPIC][-1]
    plan: Any = typestore.deserialize_cdr(plan_record.data, plan_record.msgtype)  # shaped like heeltoe_msgs/GaitPattern
    try:
        motion = motion_from_message(plan)
    except PatternMessageError as error:
        raise AnalysisError(f"{PLAN_TOPIC}: {error}") from None
    states = _samples_of_cycle(decode[JOINT_STATES_TOPIC], JOINT_STATES_TOPIC, motion.time)
    foot_pitch = motion.q[:, [0, 3]] + motion.q[:, [1, 4]] + motion.q[:, [2, 5]] + motion.q[:, [8]]
    wrench = np.zeros((motion.time.shape[0], 2, 3))
    for side, topic in enumerate(WRENCH_TOPICS):
        messages = _samples_of_cycle(decode[topic], topic, motion.time)
        in_sole_frame = np.array([(m.wrench.force.x, m.wrench.force.z, m.wrench.torque.y) for m in messages])
        wrench[:, side] = wrench_in_world_frame(in_sole_frame, foot_pitch[:, side])
    zmp = {topic: np.array([m.point.x for m in _samples_of_cycle(decode[topic], topic, motion.time)])
           for topic in (ZMP_TOPIC, KINEMATIC_ZMP_TOPIC)}
    return RecordedRun(motion=motion, params=parameters_from_message(plan.parameters),
                       tau=np.array([s.effort for s in states], dtype=float), wrench=wrench,
                       zmp_reaction=zmp[ZMP_TOPIC], zmp_kinematic=zmp[KINEMATIC_ZMP_TOPIC])


def write_run_figures(run: RecordedRun, model: RobotModel, output_dir: Path) -> list[Path]:
    """Fig. 4-6 (+ walking GIF) and Fig. 7-9 of a recorded run into ``output_dir``."""
    motion = run.motion
    if run.tau.shape != (motion.time.shape[0], 6):
        raise AnalysisError(f"{JOINT_STATES_TOPIC}: efforts of shape {run.tau.shape}, expected six per sample")
    paths = write_figures(sampled_cycle(motion.time, motion.q, motion.phase, run.params, model), output_dir)
    support = support_interval(motion.phase, contact_kinematics(model, motion.q, motion.qd))
    label = "recorded"
    figures = {
        "fig7_torques": torque_figure_from_arrays(motion.time, run.tau, label),
        "fig8_reactions": reaction_figure_from_arrays(motion.time, run.wrench, label),
        "fig9_zmp": zmp_figure_from_arrays(motion.time, run.zmp_kinematic, run.zmp_reaction, support),
    }
    speed_kmh = run.params.speed * 3.6
    stem = f"{speed_kmh:g}kmh_recorded" if math.isfinite(speed_kmh) else "recorded"
    return paths + save_figures(figures, output_dir, stem)


def main(argv: Iterable[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="bag_analysis", description=__doc__.splitlines()[0])
    parser.add_argument("recording", type=Path, help="bag folder written by recorder_node")
    parser.add_argument("--output-dir", type=Path, default=Path("output/bag_figures"), help="where the figures go")
    parser.add_argument("--urdf", type=Path, default=None, help="robot URDF (default: the shipped SURENA III)")
    arguments = parser.parse_args(None if argv is None else list(argv))
    try:
        model = load_robot_model(arguments.urdf)
        run = load_run(arguments.recording)
        paths = write_run_figures(run, model, arguments.output_dir)
    except (AnalysisError, BagMetadataError, RobotModelError, ReaderError) as error:
        print(f"bag_analysis: {error}", file=sys.stderr)
        return 1
    for path in paths:
        print(path)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
