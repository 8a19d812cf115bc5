"""The onboard monitor, ROS-free: what the node runs every cycle and the offline replay runs per bag.

``channels``   the inputs and outputs, each declared once (topics, message types, QoS kinds, values)
``units``      readings in the truck's units to SI
``estimator``  Kalman input filters (filterpy, and a compiled twin proven equal)
``pipeline``   the cycle: fresh inputs -> operating point -> model -> hysteresis -> ``CycleResult``

Other layers import the monitor from here (``from hop_monitor.monitor import Monitor``): the names
below are its public API, whichever module inside holds them.
"""

from .channels import (INPUT_NAMES, INPUTS, MODE_FIELDS, OUTPUTS, QOS_POLICIES, RESULTS_NODE_NAME, InputChannel,
                       MessageForm, ModesValue, OutputChannel, OutputContext, Publish, QosKind, QosPolicy,
                       input_channel, output_channel)
from .estimator import BACKENDS, FilterConfig, make_filter
from .pipeline import (BACKWARD_JUMP_S, CycleResult, DiagnosticsThrottle, Hysteresis, InputStatus, Mode, Monitor,
                       MonitorSettings, diagnostic_statuses, status_name)
from .units import format_number, grade_to_rad, payload_to_kg, reading_to_si

__all__ = ["INPUT_NAMES", "INPUTS", "MODE_FIELDS", "OUTPUTS", "QOS_POLICIES", "RESULTS_NODE_NAME", "InputChannel",
           "MessageForm", "ModesValue", "OutputChannel", "OutputContext", "Publish", "QosKind", "QosPolicy",
           "input_channel", "output_channel", "BACKENDS", "FilterConfig", "make_filter", "BACKWARD_JUMP_S",
           "CycleResult", "DiagnosticsThrottle", "Hysteresis", "InputStatus", "Mode", "Monitor", "MonitorSettings",
           "diagnostic_statuses", "status_name", "format_number", "grade_to_rad", "payload_to_kg", "reading_to_si"]
