"""The onboard monitor, ROS-free: what the node runs every cycle and the offline replay runs per bag.

``channels``    the inputs and outputs, each declared once (topics, message types, QoS kinds, values)
``units``       readings in the truck's units to SI
``estimator``   Kalman input filters (filterpy, and a compiled twin proven equal)
``settings``    ``MonitorSettings``, derived from the parameter schema, and the monitor's fixed limits
``hysteresis``  the verdict's hysteresis: debounce the alarm, not the truth
``batches``     the typed records a batch of cycles passes along (decisions, evaluation, text context)
``status``      the wording: messages, key-values, input statuses, mode labels, /diagnostics statuses
``result``      ``CycleResult``: what one cycle publishes, its text built on first use
``pipeline``    the cycle: fresh inputs -> operating point -> model -> hysteresis -> ``CycleResult``
``imu_frame``   the IMU's mount: readings into base_link, one way for node and replay
``imu_grade``   the road grade from the IMU's longitudinal specific force, corrected for dV/dt
``observed``    the IMU window, its observed modes (SSI, envelope) and the hop / calibration rules, off the cycle

Other layers import the monitor from here (``from hop_monitor.monitor import Monitor``): the names
below are its public API, whichever module inside holds them.
"""

from .batches import (CycleContext, CycleKind, DecisionColumns, Decisions, Evaluation, EvaluationFailure,
                      InputReadings, MonitorCounters, SplitEvaluation, StatusFacts)
from .channels import (INPUT_NAMES, INPUTS, MODE_FIELDS, OUTPUTS, QOS_POLICIES, RESULTS_NODE_NAME, InputChannel,
                       MessageForm, ModesValue, OutputChannel, OutputContext, Publish, QosKind, QosPolicy,
                       IMU_INPUT, STREAMS, StreamChannel, input_channel, output_channel)
from .estimator import BACKENDS, FilterConfig, make_filter
from .hysteresis import Hysteresis
from .imu_frame import MountRotation, rpy_to_xyzw
from .imu_grade import GradeSample, ImuGrade
from .observed import (OBSERVED_FIELDS, OBSERVED_LABELS, ImuTracker, ObservedModeRow, ObservedModes, ObservedState,
                       ObserveSettings, observe_recording, predicted_modes)
from .pipeline import Monitor
from .result import CycleResult
from .settings import (BACKWARD_JUMP_S, MAX_ACCEL_MPS2, REJECT_WINDOW_S, STANDSTILL_ENTER_MPS, STANDSTILL_EXIT_MPS,
                       MonitorSettings)
from .status import (DiagnosticsThrottle, InputStatus, Mode, ModeLabeller, StatusText, diagnostic_statuses,
                     infeasible_text, input_statuses, label_modes, no_clock_text, no_verdict_text, status_name,
                     observed_status, stopped_message, verdict_message, verdict_text)
from .units import format_number, grade_to_rad, payload_to_kg, reading_to_si

__all__ = ["INPUT_NAMES", "INPUTS", "MODE_FIELDS", "OUTPUTS", "QOS_POLICIES", "RESULTS_NODE_NAME", "InputChannel",
           "MessageForm", "ModesValue", "OutputChannel", "OutputContext", "Publish", "QosKind", "QosPolicy",
           "input_channel", "output_channel", "IMU_INPUT", "STREAMS", "StreamChannel", "BACKENDS", "FilterConfig", "make_filter", "BACKWARD_JUMP_S",
           "CycleResult", "DiagnosticsThrottle", "Hysteresis", "InputStatus", "Mode", "Monitor", "MonitorSettings",
           "diagnostic_statuses", "status_name", "stopped_message", "no_clock_text", "format_number", "grade_to_rad", "payload_to_kg", "reading_to_si",
           # settings and limits
           "MAX_ACCEL_MPS2", "REJECT_WINDOW_S", "STANDSTILL_ENTER_MPS", "STANDSTILL_EXIT_MPS",
           # the wording, usable on its own
           "ModeLabeller", "StatusText", "label_modes", "input_statuses", "verdict_message", "verdict_text",
           "infeasible_text", "no_verdict_text",
           # the observed modes (the IMU), and the grade from it
           "GradeSample", "ImuGrade", "MountRotation", "rpy_to_xyzw",
           "OBSERVED_FIELDS", "OBSERVED_LABELS", "ImuTracker", "ObservedModeRow", "ObservedModes", "ObservedState",
           "ObserveSettings", "observe_recording", "predicted_modes", "observed_status",
           # the typed batch records
           "CycleContext", "CycleKind", "DecisionColumns", "Decisions", "Evaluation", "EvaluationFailure",
           "InputReadings", "MonitorCounters", "SplitEvaluation", "StatusFacts"]
