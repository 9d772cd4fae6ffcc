"""Declared, described, range-checked ROS parameters for every node.

A node lists its parameters as :class:`Param` specs; :func:`declare` declares them all with a
``ParameterDescriptor`` (description, range), checks every value (from defaults, a
``--params-file`` or ``-p``) and raises :class:`ParameterError` naming the parameter and what
it allows. :func:`watch` validates runtime changes (``ros2 param set``) the same way. The specs
themselves need no ROS (``vtrack simulate`` checks its configuration with them).
Values are coerced the way a YAML author expects: an integer where a float is wanted is
accepted, a scalar gain where a per-axis list is allowed is accepted.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:  # ROS only where a node declares or watches: the specs load without it
    from rcl_interfaces.msg import ParameterDescriptor, SetParametersResult
    from rclpy.node import Node
    from rclpy.parameter import Parameter


class ParameterError(ValueError):
    """A parameter value outside what its spec allows; the message names the parameter."""


@dataclass(frozen=True)
class Param:
    """Specification of one parameter.

    ``default`` fixes the kind: bool, int, float, str, list[float], list[str].
    ``lengths``: allowed lengths of a list; ``per_axis``: a float that may also be given as a
    list of that many values (0 = any length). ``min``/``max`` bound every number;
    ``exclusive_min`` makes the lower bound strict (e.g. gains > 0).
    """

    name: str
    default: Any
    description: str
    min: float | None = None
    max: float | None = None
    exclusive_min: bool = False
    choices: tuple[str, ...] | None = None
    lengths: tuple[int, ...] | None = None
    per_axis: int | None = None
    read_only: bool = False

    def allowed(self) -> str:
        """Human-readable statement of what the parameter allows."""
        parts = [_kind(self.default)]
        if self.per_axis is not None:
            parts = ["a number or a list of numbers"]
        if self.choices:
            parts.append("one of " + ", ".join(self.choices))
        if self.min is not None or self.max is not None:
            lo = "-inf" if self.min is None else f"{self.min:g}"
            hi = "inf" if self.max is None else f"{self.max:g}"
            parts.append(f"in {'(' if self.exclusive_min else '['}{lo}, {hi}]")
        if self.lengths:
            parts.append("of length " + " or ".join(str(n) for n in self.lengths))
        return " ".join(parts)

    def descriptor(self) -> ParameterDescriptor:
        from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor

        desc = ParameterDescriptor(
            name=self.name,
            description=self.description,
            additional_constraints=f"allowed: {self.allowed()}",
            read_only=self.read_only,
            dynamic_typing=True,
        )
        if isinstance(self.default, float) and self.per_axis is None:
            lo = -1e308 if self.min is None else self.min
            hi = 1e308 if self.max is None else self.max
            desc.floating_point_range = [FloatingPointRange(from_value=lo, to_value=hi)]
        elif isinstance(self.default, int) and not isinstance(self.default, bool):
            lo = -(2**62) if self.min is None else int(self.min)
            hi = 2**62 if self.max is None else int(self.max)
            desc.integer_range = [IntegerRange(from_value=lo, to_value=hi, step=1)]
        return desc

    def check(self, value: Any) -> Any:
        """Return the value coerced to the spec's kind, or raise :class:`ParameterError`."""
        try:
            coerced = self._coerce(value)
        except (TypeError, ValueError) as exc:
            raise ParameterError(
                f"parameter '{self.name}': {exc}; allowed: {self.allowed()}"
            ) from None
        return coerced

    def _coerce(self, value: Any) -> Any:
        d = self.default
        if isinstance(d, bool):
            if not isinstance(value, bool):
                raise TypeError(f"got {value!r}, expected true or false")
            return value
        if isinstance(d, str):
            if not isinstance(value, str):
                raise TypeError(f"got {value!r}, expected a string")
            if self.choices and value not in self.choices:
                raise ValueError(f"got {value!r}")
            return value
        if self.per_axis is not None or isinstance(d, list | tuple):
            if value is None and isinstance(d, list | tuple):
                value = []  # rclpy gives an empty YAML / -p list as NOT_SET (None)
            if isinstance(value, list | tuple) or hasattr(value, "tolist"):
                items = list(value)
                if isinstance(d, list | tuple) and d and isinstance(d[0], str):
                    if not all(isinstance(v, str) for v in items):
                        raise TypeError(f"got {value!r}, expected a list of strings")
                    self._check_length(items)
                    return items
                numbers = [self._number(v) for v in items]
                # a default of [] (e.g. a gain derived from the model) may be given empty
                empty_ok = isinstance(d, list | tuple) and not d and not numbers
                if self.per_axis and len(numbers) != self.per_axis and not empty_ok:
                    raise ValueError(f"got {len(numbers)} values, expected {self.per_axis}")
                self._check_length(numbers)
                return numbers
            if self.per_axis is not None:
                return self._number(value)
            raise TypeError(f"got {value!r}, expected a list")
        if isinstance(d, int):
            if isinstance(value, bool) or not isinstance(value, int):
                raise TypeError(f"got {value!r}, expected an integer")
            self._check_range(value)
            return value
        return self._number(value)

    def _check_length(self, items: list) -> None:
        if self.lengths and len(items) not in self.lengths:
            raise ValueError(f"got {len(items)} values")

    def _number(self, value: Any) -> float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise TypeError(f"got {value!r}, expected a number")
        number = float(value)
        if not math.isfinite(number):
            raise ValueError(f"got {value!r}, expected a finite number")
        self._check_range(number)
        return number

    def _check_range(self, number: float) -> None:
        if self.min is not None and (
            number < self.min or (self.exclusive_min and number <= self.min)
        ):
            raise ValueError(f"got {number:g}")
        if self.max is not None and number > self.max:
            raise ValueError(f"got {number:g}")


# every node's: read by nodes.runtime.run, which builds the executor after the node
EXECUTOR = Param(
    "executor",
    "events",
    "rclpy executor spinning the node: events (rclpy.experimental.EventsExecutor, a C++ event "
    "queue: no Python wait-set pass per message) or single_threaded (rclpy's default)",
    choices=("events", "single_threaded"),
    read_only=True,
)


# the control loop's nodes' (controller, vision): read by nodes.runtime.run after the node is
# built, as ros2_control's controller_manager reads its own
THREAD_PRIORITY = Param(
    "thread_priority",
    0,
    "SCHED_FIFO priority of the node's thread, as ros2_control's thread_priority (1-99; needs "
    "CAP_SYS_NICE or an rtprio limit, else the node says so once and runs normally); 0: the "
    "normal scheduler",
    min=0,
    max=99,
    read_only=True,
)


def _kind(default: Any) -> str:
    if isinstance(default, bool):
        return "a boolean"
    if isinstance(default, str):
        return "a string"
    if isinstance(default, int):
        return "an integer"
    if isinstance(default, float):
        return "a number"
    if default and isinstance(default[0], str):
        return "a list of strings"
    return "a list of numbers"


def declare(node: Node, specs: Sequence[Param]) -> dict[str, Any]:
    """Declare every spec on ``node`` and return the checked values by name.

    Raises :class:`ParameterError` for the first bad value, and for a parameter given in a
    parameter file that the node does not know (a typo would otherwise be silently ignored).
    """
    from rclpy.exceptions import InvalidParameterValueException

    values: dict[str, Any] = {}
    for spec in specs:
        default = list(spec.default) if isinstance(spec.default, tuple) else spec.default
        try:
            param = node.declare_parameter(spec.name, default, spec.descriptor())
        except InvalidParameterValueException:  # rclpy's own check of the descriptor's range
            override = (getattr(node, "_parameter_overrides", {}) or {}).get(spec.name)
            value = default if override is None else override.value
            raise ParameterError(
                f"parameter '{spec.name}': got {value!r}; allowed: {spec.allowed()}"
            ) from None
        values[spec.name] = spec.check(param.value)
    known = {spec.name for spec in specs} | {"use_sim_time"}
    overrides = getattr(node, "_parameter_overrides", {}) or {}
    unknown = sorted(
        name for name in overrides if name not in known and not name.startswith("qos_")
    )
    if unknown:
        raise ParameterError(
            f"unknown parameter '{unknown[0]}' for node '{node.get_name()}'; known: "
            + ", ".join(sorted(known))
        )
    return values


def watch(
    node: Node,
    specs: Sequence[Param],
    on_change: Callable[[dict[str, Any]], str | None],
) -> None:
    """Validate runtime parameter changes with the same specs.

    ``on_change`` receives the checked new values by name and may return a reason to refuse
    (e.g. a combination that is inconsistent); a refused change leaves the old values.
    """
    from rcl_interfaces.msg import SetParametersResult

    by_name = {spec.name: spec for spec in specs}

    def callback(params: list[Parameter]) -> SetParametersResult:
        changed: dict[str, Any] = {}
        for p in params:
            spec = by_name.get(p.name)
            if spec is None:
                continue
            if spec.read_only:
                return SetParametersResult(successful=False, reason=f"'{p.name}' is read-only")
            try:
                changed[p.name] = spec.check(p.value)
            except ParameterError as exc:
                return SetParametersResult(successful=False, reason=str(exc))
        if changed:
            reason = on_change(changed)
            if reason:
                return SetParametersResult(successful=False, reason=reason)
        return SetParametersResult(successful=True)

    node.add_on_set_parameters_callback(callback)
