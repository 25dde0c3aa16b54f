"""ROS parameter plumbing shared by the project's nodes: descriptors and integer-for-double input."""

from __future__ import annotations

from typing import Callable, Collection

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.parameter import Parameter


def descriptor(description: str, *, read_only: bool = False,
               value_range: tuple[float, float] | None = None,
               integer: bool = False) -> ParameterDescriptor:
    """A descriptor with an integer or floating-point range (``integer`` selects which)."""
    result = ParameterDescriptor(description=description, read_only=read_only)
    if value_range is not None and integer:
        result.integer_range = [IntegerRange(from_value=int(value_range[0]),
                                             to_value=int(value_range[1]))]
    elif value_range is not None:
        result.floating_point_range = [FloatingPointRange(
            from_value=float(value_range[0]), to_value=float(value_range[1]))]
    return result


def integers_as_doubles(doubles: Collection[str], double_arrays: Collection[str] = ()
                        ) -> Callable[[list[Parameter]], list[Parameter]]:
    """A pre-set-parameters callback that takes an integer given for a double parameter as the
    double it means (``ros2 param set /sim speed_rpm 3000`` sends an integer), element-wise for
    the double arrays."""
    def convert(parameters: list[Parameter]) -> list[Parameter]:
        accepted = []
        for parameter in parameters:
            if parameter.name in doubles and parameter.type_ == Parameter.Type.INTEGER:
                parameter = Parameter(parameter.name, Parameter.Type.DOUBLE, float(parameter.value))
            elif (parameter.name in double_arrays
                  and parameter.type_ == Parameter.Type.INTEGER_ARRAY):
                parameter = Parameter(parameter.name, Parameter.Type.DOUBLE_ARRAY,
                                      [float(v) for v in parameter.value])
            accepted.append(parameter)
        return accepted
    return convert
