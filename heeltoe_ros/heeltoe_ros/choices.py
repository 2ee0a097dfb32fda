"""Named string choices (the suite's ``enum.StrEnum`` types) read from plain strings.

Pure Python, no ROS: the numerical packages import it.  Each choice is a :class:`Choice`
(an ``enum.StrEnum``) defined once, in the package lowest in the data flow that needs it; its members ARE the
strings ROS parameters, messages, the pattern store and JSON files carry, so they compare
equal to, format as and serialise as those strings.
"""

from __future__ import annotations

import contextlib
from enum import StrEnum
from typing import TypeVar


class Choice(StrEnum):
    """The base of the suite's named choices: a ``StrEnum`` whose repr is its value's, so the
    repr of settings holding one (a GA checkpoint's identity, ``optimisation.problem_key``) and
    messages naming one read exactly as they did when the choices were plain strings."""

    def __repr__(self) -> str:
        return repr(self.value)


Member = TypeVar("Member", bound=StrEnum)


def choice_list(kind: type[StrEnum]) -> str:
    """The allowed values of ``kind`` for a message: ``'a', 'b'``."""
    return ", ".join(repr(member.value) for member in kind)


def parse_choice(kind: type[Member], value: object, name: str) -> Member:
    """``value`` as a member of ``kind``; ValueError naming ``name`` and the allowed values if it is none."""
    if type(value) is kind:  # already a member (the per-evaluation calls): itself, without the enum's lookup
        return value
    if isinstance(value, str):
        with contextlib.suppress(ValueError):
            return kind(value)
    raise ValueError(f"{name} must be one of {choice_list(kind)}, got {value!r}")
