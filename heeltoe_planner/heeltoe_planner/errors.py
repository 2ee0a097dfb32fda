"""Errors raised by the gait planner."""

from __future__ import annotations


class GaitPlanningError(ValueError):
    """Base of every error the planner raises for a gait it cannot plan.

    ``kind`` and ``amount`` say what failed and by how much, in a form that survives
    a service response (the optimiser grades its penalty by them).
    """

    kind: str = "invalid_parameters"
    amount: float = 1.0


class GaitParameterError(GaitPlanningError):
    """A gait parameter is invalid; ``field`` names the GaitParameters field at fault."""

    def __init__(self, field: str, message: str) -> None:
        super().__init__(f"{field}: {message}")
        self.field = field
        self.message = message


class InverseKinematicsError(GaitPlanningError):
    """A leg cannot reach its ankle target, or its knee would be straighter than allowed.

    ``side`` is "right" or "left", ``sample`` the index into the evaluated times,
    ``time`` that time (s), ``kind`` one of "overreach", "underreach" (amount in m:
    how far the hip-ankle distance lies outside the leg's range) or "knee_straight"
    (amount in rad: how far the knee angle falls below the bound).
    """

    def __init__(self, side: str, sample: int, time: float, kind: str, amount: float) -> None:
        unit = "rad" if kind == "knee_straight" else "m"
        super().__init__(
            f"{side} leg {kind} by {amount:.6g} {unit} at sample {sample} (t = {time:.6g} s)"
        )
        self.side = side
        self.sample = sample
        self.time = time
        self.kind = kind
        self.amount = amount


ECHO_LIMIT = 64
"""Characters of a request's text quoted back in an error message."""


def quoted(text: str, limit: int = ECHO_LIMIT) -> str:
    """``text`` in quotes for an error message, cut to ``limit`` characters with its length said.

    A client that sends a megabyte of text must not get a megabyte back.
    """
    text = str(text)
    if len(text) <= limit:
        return repr(text)
    return f"{text[:limit]!r}... ({len(text)} characters)"
