"""Typed, described ROS parameters for every heeltoe node, with YAML defaults.

Each node lists its parameters as ``ParameterSpec``s (type, description, range or
choices, whether a change at run time can be honoured) and turns the declared values
into one frozen settings object, which is all its code reads.  The defaults are the
``/**: ros__parameters:`` section of the package's ``config/<file>.yaml`` (nested keys
joined with dots): the wildcard matches any node name, so a renamed node or a second
instance finds the same defaults, and ``--ros-args -p`` / ``--params-file`` override
them as usual.

Conventions: SI units, stated in the description; a numeric limit that is part of
the range (inclusive) goes into the descriptor's FloatingPointRange/IntegerRange so
``ros2 param describe`` shows it; an exclusive bound (``above``) is checked here.
``read_only`` is true unless the node reads the value afresh for each request.  A bad
value at start-up raises ParameterError (one line naming the parameter; ``run_node``
exits 2 with it); a bad value set at run time is refused with the same reason.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Generic, TypeVar

import yaml
from ament_index_python.packages import get_package_share_directory
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, SetParametersResult
from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException
from rclpy.node import Node
from rclpy.parameter import Parameter

WILDCARD = "/**"
"""The params-file key every node name matches."""

_TYPES = {bool: Parameter.Type.BOOL, int: Parameter.Type.INTEGER, float: Parameter.Type.DOUBLE,
          str: Parameter.Type.STRING}


class ParameterError(ValueError):
    """A parameter value a node cannot use; the message names the parameter and says why."""


@dataclass(frozen=True)
class ParameterSpec:
    """One declared parameter: ROS name (dots for nesting), Python type and its limits.

    ``minimum``/``maximum`` are inclusive; ``above`` is an exclusive lower bound (e.g. a
    friction coefficient > 0); ``choices`` lists the allowed strings.
    """

    name: str
    type: type
    description: str
    minimum: float | None = None
    maximum: float | None = None
    above: float | None = None
    choices: tuple[str, ...] = ()
    read_only: bool = True

    def descriptor(self) -> ParameterDescriptor:
        limits = self.description
        if self.choices:
            limits += f" (one of: {', '.join(self.choices)})"
        if self.above is not None:
            limits += f" (> {self.above:g})"
        descriptor = ParameterDescriptor(name=self.name, type=_TYPES[self.type].value, description=limits,
                                         read_only=self.read_only)
        if self.minimum is not None and self.maximum is not None:
            if self.type is float:
                descriptor.floating_point_range = [FloatingPointRange(from_value=float(self.minimum),
                                                                      to_value=float(self.maximum))]
            elif self.type is int:
                descriptor.integer_range = [IntegerRange(from_value=int(self.minimum), to_value=int(self.maximum),
                                                         step=1)]
        return descriptor

    def problem(self, value: object) -> str:
        """'' if ``value`` is allowed, else a one-line reason naming the parameter."""
        if type(value) is not self.type:
            return f"{self.name} must be a {self.type.__name__}, is {value!r} ({type(value).__name__})"
        if self.choices and value not in self.choices:
            return f"{self.name} must be one of {', '.join(self.choices)}, is '{value}'"
        if not isinstance(value, (int, float)):  # strings: only the type and the choices apply
            return ""
        if self.type is float and not math.isfinite(value):
            return f"{self.name} must be a finite number, is {value}"
        if self.minimum is not None and value < self.minimum:
            return f"{self.name} must be >= {self.minimum:g}, is {value}"
        if self.maximum is not None and value > self.maximum:
            return f"{self.name} must be <= {self.maximum:g}, is {value}"
        if self.above is not None and not value > self.above:
            return f"{self.name} must be > {self.above:g}, is {value}"
        return ""


def defaults_file(package: str, file_name: str) -> Path:
    """Path of ``config/<file_name>`` installed with ``package``."""
    return Path(get_package_share_directory(package)) / "config" / file_name


def flatten(tree: dict, prefix: str = "") -> dict[str, object]:
    """{'a': {'b': 1}} -> {'a.b': 1}."""
    flat: dict[str, object] = {}
    for key, value in tree.items():
        name = f"{prefix}{key}"
        if isinstance(value, dict):
            flat.update(flatten(value, f"{name}."))
        else:
            flat[name] = value
    return flat


def yaml_defaults(package: str, file_name: str) -> dict[str, object]:
    """The ``/**`` section's parameters of a package's defaults file, flattened."""
    document = yaml.safe_load(defaults_file(package, file_name).read_text()) or {}
    return flatten(document.get(WILDCARD, {}).get("ros__parameters", {}))


Settings = TypeVar("Settings")


class NodeSettings(Generic[Settings]):
    """A node's declared parameters and the settings object built from them.

    ``build(values)`` turns {name: value} into the node's frozen settings (raising
    ParameterError for a combination it cannot use); ``current`` is the latest one.
    Run-time changes of parameters that are not read-only are checked by the
    on-set-parameters callback (each value, then the whole new combination) and, when
    accepted, ``current`` is rebuilt and ``on_change(settings)`` called.
    """

    def __init__(self, node: Node, package: str, file_name: str, specs: tuple[ParameterSpec, ...],
                 build: Callable[[Mapping[str, object]], Settings],
                 on_change: Callable[[Settings], None] | None = None) -> None:
        self.node, self.specs, self.build, self.on_change = node, {spec.name: spec for spec in specs}, build, on_change
        defaults = yaml_defaults(package, file_name)
        if set(defaults) != set(self.specs):
            raise ParameterError(f"{file_name} and the declared parameters differ: "
                                 f"{sorted(set(defaults) ^ set(self.specs))}")
        for name, spec in self.specs.items():
            try:
                node.declare_parameter(name, defaults[name], spec.descriptor())
            except InvalidParameterTypeException as error:
                raise ParameterError(f"{name} must be a {spec.type.__name__}: {error}") from None
            except InvalidParameterValueException as error:
                raise ParameterError(f"{name}: {error}") from None
        self.current: Settings = self.checked(self.values())
        node.add_on_set_parameters_callback(self.check_change)
        node.add_post_set_parameters_callback(self.apply_change)

    def values(self) -> dict[str, object]:
        return {name: self.node.get_parameter(name).value for name in self.specs}

    def checked(self, values: Mapping[str, object]) -> Settings:
        """Settings from ``values``; ParameterError with the first problem."""
        for name, value in values.items():
            reason = self.specs[name].problem(value)
            if reason:
                raise ParameterError(reason)
        return self.build(values)

    def check_change(self, parameters: list[Parameter]) -> SetParametersResult:
        """Accept a run-time change only if every value and the new combination are usable
        (rclpy has refused read-only parameters and wrong types before this is called)."""
        proposed = self.values()
        for parameter in parameters:
            spec = self.specs.get(parameter.name)
            if spec is None:
                return SetParametersResult(successful=False, reason=f"{parameter.name} is not a parameter of "
                                                                    f"{self.node.get_name()}")
            proposed[parameter.name] = parameter.value
        try:
            self.checked(proposed)
        except ParameterError as error:
            return SetParametersResult(successful=False, reason=str(error))
        return SetParametersResult(successful=True)

    def apply_change(self, parameters: list[Parameter]) -> None:
        self.current = self.checked(self.values())
        self.node.get_logger().info("parameters changed: " + ", ".join(
            f"{parameter.name}={parameter.value!r}" for parameter in parameters))
        if self.on_change is not None:
            self.on_change(self.current)
