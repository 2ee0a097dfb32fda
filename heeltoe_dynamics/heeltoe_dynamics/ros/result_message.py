"""The one conversion each way between a DynamicsResult and heeltoe_msgs/DynamicsResult.

``result_to_message`` is what the dynamics node answers ``compute_dynamics`` with;
``arrays_from_message`` reads such an answer back (the optimiser's service loop scores
from it).  Per-sample rows travel as flat row-major float64 arrays, which rclpy copies as
bytes.  The message holds the distinct infeasibility reasons of the cycle, not one per
sample, and neither the foot phases nor the friction coefficient.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from heeltoe_dynamics.contacts import Split
from heeltoe_dynamics.dynamics import DynamicsResult
from heeltoe_dynamics.parameters import CONTACT_POINTS
from heeltoe_msgs.msg import DynamicsResult as DynamicsResultMsg
from heeltoe_planner.robot_model import JOINT_NAMES, SIDES
from heeltoe_planner.ros.messages import float64_field


class DynamicsMessageError(ValueError):
    """A DynamicsResult message whose arrays do not fit its cycle."""


@dataclass(frozen=True)
class DynamicsArrays:
    """A DynamicsResult message's contents as arrays, shapes as in DynamicsResult: ``time`` (N,)
    s, ``tau`` (N, 6) N m, ``wrench`` (N, 2, 3), ``zmp_kinematic``, ``zmp_reaction`` (N,) and
    ``support_interval`` (N, 2) world x in m, ``foot_point_height`` (N, 2, 3) m, ``feasible``
    (N,) bool, the distinct ``infeasibility_reasons`` and the split."""

    time: np.ndarray
    tau: np.ndarray
    wrench: np.ndarray
    zmp_kinematic: np.ndarray
    zmp_reaction: np.ndarray
    support_interval: np.ndarray
    foot_point_height: np.ndarray
    feasible: np.ndarray
    infeasibility_reasons: tuple[str, ...]
    split: str


def result_to_message(result: DynamicsResult) -> DynamicsResultMsg:
    """Flatten a DynamicsResult into its message (row-major arrays)."""
    return DynamicsResultMsg(
        joint_names=list(JOINT_NAMES),
        time=float64_field(result.time),
        effort=float64_field(result.tau),
        right_wrench=float64_field(result.wrench[:, 0, :]),
        left_wrench=float64_field(result.wrench[:, 1, :]),
        zmp_kinematic=float64_field(result.zmp_kinematic),
        zmp_reaction=float64_field(result.zmp_reaction),
        support_min=float64_field(result.support_interval[:, 0]),
        support_max=float64_field(result.support_interval[:, 1]),
        foot_point_height=float64_field(result.foot_point_height),
        feasible=result.feasible.tolist(),
        infeasibility_reasons=sorted(set(result.reason.tolist()) - {""}),  # np.unique's result, 0.006 ms instead of 0.11
        double_support_split=result.split,
    )


def arrays_from_message(message: DynamicsResultMsg, samples: int) -> DynamicsArrays:
    """The arrays of a message answering for a cycle of ``samples`` samples; DynamicsMessageError
    naming the first field whose length does not fit (or an unknown split or joint order)."""
    if list(message.joint_names) != list(JOINT_NAMES):
        raise DynamicsMessageError(f"joint_names are {list(message.joint_names)[:8]}, not {list(JOINT_NAMES)}")
    if message.double_support_split not in tuple(Split):
        raise DynamicsMessageError(f"double_support_split {message.double_support_split[:40]!r} is not a split")
    columns = {"time": 1, "effort": len(JOINT_NAMES), "right_wrench": 3, "left_wrench": 3, "zmp_kinematic": 1,
               "zmp_reaction": 1, "support_min": 1, "support_max": 1,
               "foot_point_height": len(SIDES) * len(CONTACT_POINTS), "feasible": 1}
    arrays = {}
    for field, width in columns.items():
        values = np.asarray(getattr(message, field), dtype=bool if field == "feasible" else float)
        if values.shape != (samples * width,):
            raise DynamicsMessageError(f"{field} has {values.shape[0]} values, not {samples * width} "
                                       f"({samples} samples x {width})")
        arrays[field] = values
    return DynamicsArrays(
        time=arrays["time"],
        tau=arrays["effort"].reshape(samples, -1),
        wrench=np.stack([arrays["right_wrench"].reshape(samples, 3), arrays["left_wrench"].reshape(samples, 3)],
                        axis=1),
        zmp_kinematic=arrays["zmp_kinematic"],
        zmp_reaction=arrays["zmp_reaction"],
        support_interval=np.stack([arrays["support_min"], arrays["support_max"]], axis=1),
        foot_point_height=arrays["foot_point_height"].reshape(samples, len(SIDES), len(CONTACT_POINTS)),
        feasible=arrays["feasible"],
        infeasibility_reasons=tuple(message.infeasibility_reasons),
        split=message.double_support_split,
    )
