"""rosbag2 files without ROS (rosbags): synthetic telemetry, the offline replay and its outputs.

Every topic, message type and QoS comes from the channel registry (``monitor.INPUTS``, ``monitor.OUTPUTS``).

``scenarios``  synthetic haul-cycle telemetry (speed, grade, payload over time)
``format``     a rosbag2 writer producing Jazzy's metadata (MCAP and sqlite3)
``qos``        a registry QoS kind as the rosbags ``Qos`` a bag's metadata stores
``topics``     the registry's topics as a bag names them (inputs in the root namespace, outputs of /hop_monitor)
``messages``   the typestore and one CDR builder per message type (Float64, String, Float64MultiArray, diagnostics)
``storage``    open and validate a bag, open a writer, the overwrite guard (WRITTEN_BY), partial-bag cleanup
``synth``      a scenario written as a bag of the inputs
``inputs``     a bag's inputs read as SI columns (``InputMessages``)
``replay``     the monitor run over a bag (``ReplayResult``), its summary, two params files side by side
               (``compare_replays``: ``ReplayComparison``)
``outputs``    the replay's files: timeline.csv, summary.json, report.png, the results bag

Other layers import bags from here (``from hop_monitor.bags import replay, open_reader``): the names
below are its public API, whichever module inside holds them.
"""

from .inputs import InputMessages, read_inputs
from .messages import TYPESTORE
from .outputs import (COMPARE_TIMELINE_FIELDS, TIMELINE_FIELDS, config_label, write_replay_outputs, write_results_bag,
                      write_timeline)
from .qos import rosbags_qos
from .replay import ReplayComparison, ReplayResult, VerdictDifference, compare_replays, replay, summarize
from .scenarios import SCENARIOS, Telemetry, describe, generate
from .storage import WRITTEN_BY, discard_partial, not_our_bag, open_reader, open_writer, prepare_output
from .synth import BAG_EPOCH_NS, write_synth
from .topics import DEFAULT_INPUT_TOPICS, HOP_MONITOR_TOPICS, RESULTS_TOPICS, input_topic

__all__ = ["TYPESTORE", "WRITTEN_BY", "open_writer", "open_reader", "prepare_output", "discard_partial",
           "not_our_bag", "rosbags_qos", "input_topic", "DEFAULT_INPUT_TOPICS", "RESULTS_TOPICS",
           "HOP_MONITOR_TOPICS", "replay", "ReplayResult", "summarize", "compare_replays", "ReplayComparison",
           "VerdictDifference", "TIMELINE_FIELDS", "COMPARE_TIMELINE_FIELDS", "config_label", "read_inputs",
           "InputMessages", "write_replay_outputs", "write_results_bag", "write_timeline", "write_synth", "BAG_EPOCH_NS",
           "SCENARIOS", "Telemetry", "generate", "describe"]
