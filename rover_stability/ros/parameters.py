"""rcl_interfaces descriptors of the ``stability_monitor`` node's parameters.

The parameters themselves (specs, validation, params files) are ROS-free:
:mod:`rover_stability.pipeline.monitor_settings`.
"""
from __future__ import annotations

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor

from rover_stability.pipeline.config import one_of
from rover_stability.pipeline.monitor_settings import ParamSpec


def descriptor(spec: ParamSpec) -> ParameterDescriptor:
    """The ParameterDescriptor of a spec: description, read-only, range, choices."""
    d = ParameterDescriptor(name=spec.name, description=spec.description, read_only=spec.read_only)
    if spec.low is not None and spec.high is not None:
        if isinstance(spec.default, bool):
            pass
        elif isinstance(spec.default, int):
            d.integer_range = [IntegerRange(from_value=int(spec.low), to_value=int(spec.high), step=1)]
        elif isinstance(spec.default, float):
            d.floating_point_range = [FloatingPointRange(from_value=float(spec.low),
                                                         to_value=float(spec.high), step=0.0)]
    if spec.choices:
        d.additional_constraints = "one of: " + one_of(spec.choices)
    return d
