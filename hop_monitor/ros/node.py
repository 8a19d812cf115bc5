"""``hop_monitor_node``: the rclpy shell around ``monitor.Monitor`` (README "The node").

It subscribes to every input of ``monitor.INPUTS`` (relative, remappable, sensor-data QoS, QoS
overridable: ``speed``, ``grade``, ``payload``) and publishes every output of ``monitor.OUTPUTS``
by its publish rule (``~/margin``, ``~/robust_margin``, ``~/max_safe_speed``, ``~/verdict`` latched,
``~/modes``, ``/diagnostics``). All physics is in the core; this module converts messages only
(``ros.messages``, QoS from ``ros.qos``).

With ``observe.enabled`` it also watches the frame IMU (``monitor.IMU_INPUT``: sensor_msgs/Imu on the relative,
remappable ``imu``, sensor QoS, overridable): every message goes to a ``monitor.observed.ImuTracker`` (a bad one is
counted there and never reaches the margin path), every cycle with a verdict hands it the model's predicted
modes, and a timer of its own (``observe.update_period_s``, own callback group) identifies the observed modes,
publishes ``~/observed_modes`` and leaves the result for the next cycle's /diagnostics ("observed modes").

One thread: the node spins on a SingleThreadedExecutor. The update (SSI on a 60 s window, ~20-25 ms of
numpy/scipy, much of it Python-level and holding the GIL) then delays the cycle that falls due while it runs by
at most its duration, once per update period; the cycle's own compute is unchanged (bench/node_bench.py
measures both). A MultiThreadedExecutor would not run the two in parallel under the GIL (it would interleave
them at the interpreter's switch interval, stretching every cycle that overlaps an update instead of delaying
one), costs more per callback, and would need locking around the tracker; the callback groups are already
separate should a GIL-free SSI make it worth it.
"""

from __future__ import annotations

import gc
import math
import signal
import sys
import time
from dataclasses import dataclass
from typing import Any, Callable, Sequence

import rclpy
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, SetParametersResult
from rclpy.exceptions import ParameterException
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
from rclpy.clock import Clock, ClockType, JumpThreshold
from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions
from rclpy.utilities import remove_ros_args
from rosgraph_msgs.msg import Clock as ClockMsg

from ..errors import ConfigError
from ..monitor import (BACKWARD_JUMP_S, IMU_INPUT, INPUTS, OUTPUTS, CycleResult, DiagnosticsThrottle, InputChannel,
                       MessageForm, Monitor, MonitorSettings, OutputChannel, OutputContext, Publish, no_clock_text,
                       status_name, stopped_message)
from ..monitor import ImuGrade, ImuTracker, ObservedModes, ObserveSettings
from ..model.params import ALL_PARAMS, FLOAT_ARRAY, NODE_NAME, ParamSpec, default_config_path, is_ros_own, \
    load_params_file, read_params_file, resolve_params_files, ros_params_files, validate_params, validate_value
from ..model.stability import DiagnosticLevel
from ..model.truck import TruckDescription
from .messages import DIAGNOSTIC_ARRAY, STALE_VALUES, Builder, builder, cleared_values, diagnostic_array, message_class
from .qos import qos_profile, subscription_qos

__all__ = ["HopMonitorNode", "main"]

# Settings that may change while the node runs (the rest are read-only).
LIVE = {p.name for p in ALL_PARAMS if not p.read_only}
# use_sim_time with no /clock for this many wall seconds: a STALE status says so (checked every period)
CLOCK_TIMEOUT_S = 3.0
CLOCK_WATCHDOG_PERIOD_S = 0.5
CLOCK_QOS = QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT)  # as rclpy's TimeSource subscribes


def _descriptor(spec: ParamSpec) -> ParameterDescriptor:
    # dynamic typing: our validator checks types, with messages that name the parameter (and
    # accepts an integer for a float parameter, as a YAML author expects)
    d = ParameterDescriptor(description=f"{spec.description}" + (f" [{spec.unit}]" if spec.unit else ""),
                            read_only=spec.read_only, dynamic_typing=True)
    if spec.choices:
        d.additional_constraints = "one of: " + ", ".join(spec.choices)
    elif spec.kind is FLOAT_ARRAY:  # a DOUBLE_ARRAY (rclpy types an empty list as a BYTE_ARRAY: [] is accepted)
        d.additional_constraints = spec.range_text()
    elif spec.kind is float and spec.lo is not None and spec.hi is not None:
        d.floating_point_range = [FloatingPointRange(from_value=float(spec.lo), to_value=float(spec.hi), step=0.0)]
        if spec.lo_open:
            d.additional_constraints = f"must be > {spec.lo:g}"
    elif spec.kind is int and spec.lo is not None and spec.hi is not None:
        d.integer_range = [IntegerRange(from_value=int(spec.lo), to_value=int(spec.hi), step=1)]
    return d


_SPECS = {p.name: p for p in ALL_PARAMS}


def _as_declared_type(p: Parameter) -> Parameter:
    """An integer for a float parameter (``-p x:=5000``, ``x: 5000`` in YAML) becomes a double, and a whole
    double for an integer one an integer, so the parameter keeps its declared type (ros2 param get shows
    a double); a float array given as integers (``[1, 2]``) becomes a DOUBLE_ARRAY, and an empty one (``[]``,
    which rcl reads as NOT_SET) an empty array; anything else is left for the validator, which names the
    parameter."""
    spec = _SPECS.get(p.name)
    if spec is None:
        return p
    if spec.kind is FLOAT_ARRAY:
        if p.type_ == Parameter.Type.INTEGER_ARRAY:
            return Parameter(p.name, Parameter.Type.DOUBLE_ARRAY, [float(x) for x in p.value])
        if p.type_ == Parameter.Type.NOT_SET:
            return Parameter(p.name, Parameter.Type.DOUBLE_ARRAY, [])
        return p
    if spec.kind is float and p.type_ == Parameter.Type.INTEGER:
        return Parameter(p.name, Parameter.Type.DOUBLE, float(p.value))
    if spec.kind is int and p.type_ == Parameter.Type.DOUBLE and math.isfinite(p.value) and p.value.is_integer():
        return Parameter(p.name, Parameter.Type.INTEGER, int(p.value))
    return p


def _coerce_numbers(changes: list[Parameter]) -> list[Parameter]:
    """Pre-set callback: the same conversion for parameters set while the node runs."""
    return [_as_declared_type(p) for p in changes]


def _cli_param_names(args: Sequence[str]) -> set[str]:
    """Names set with ``-p NAME:=VALUE`` / ``--param NAME:=VALUE`` inside ``--ros-args``."""
    out, inside = set(), False
    for i, a in enumerate(args):
        if a == "--ros-args":
            inside = True
        elif a == "--":
            inside = False
        elif inside and a in ("-p", "--param") and i + 1 < len(args) and ":=" in args[i + 1]:
            out.add(args[i + 1].split(":=", 1)[0])
    return out


@dataclass(slots=True)
class _Output:
    """One output of ``monitor.OUTPUTS`` on this node: its publisher, message builder and publish state
    (the channel's rule, value and the publisher's publish are kept bound: the cycle loop reads them)."""

    channel: OutputChannel
    publisher: Any  # rclpy Publisher
    build: Builder
    rule: Publish = Publish.EVERY_CYCLE
    value: Callable[[CycleResult, OutputContext], Any] | None = None
    publish: Callable[[Any], None] | None = None
    last: Any = None  # Publish.ON_CHANGE: the value last published (None: nothing yet)
    throttle: DiagnosticsThrottle | None = None  # Publish.THROTTLED

    def __post_init__(self) -> None:
        self.rule, self.value, self.publish = self.channel.publish, self.channel.value, self.publisher.publish
        if self.rule is Publish.THROTTLED:
            self.throttle = DiagnosticsThrottle()


_EVERY_CYCLE, _ON_CHANGE = Publish.EVERY_CYCLE, Publish.ON_CHANGE  # (module globals: read once a cycle each)


class HopMonitorNode(Node):
    """Subscribes to every ``monitor.INPUTS`` channel, publishes every ``monitor.OUTPUTS`` channel."""

    def __init__(self, *, global_args: Sequence[str] | None = None, **node_kwargs: Any) -> None:
        """``global_args``: the process command line rclpy.init was given (default ``sys.argv``, as
        rclpy.init's); its ``--params-file`` arguments and those of ``cli_args`` are the node's files."""
        super().__init__(NODE_NAME, **node_kwargs)
        self.fqn = self.get_fully_qualified_name()
        self._final_sent = False
        # ---- the params files, checked against this node's name as rcl matches them (a file none of
        # whose sections applies to this node is refused, not silently left out); rclpy has applied the
        # same sections to self._parameter_overrides, and the node runs on those values
        args = ([] if node_kwargs.get("use_global_arguments", True) is False else
                list(sys.argv if global_args is None else global_args)) + list(node_kwargs.get("cli_args") or [])
        files = ros_params_files(args)
        from_files, any_node = resolve_params_files(files, self.fqn) if files else ({}, set())
        self._params_files = files
        self._coerce_overrides()
        explicit = _cli_param_names(args) | {p.name for p in node_kwargs.get("parameter_overrides") or []}
        src = " + ".join(files)
        for spec in ALL_PARAMS:
            given = self._parameter_overrides.get(spec.name)
            if spec.name in from_files and spec.name not in explicit and (
                    given is None or validate_value(spec.name, given.value) !=
                    validate_value(spec.name, from_files[spec.name])):
                raise ConfigError(f"{src}: {spec.name}: the node would run on {given and given.value!r}, not the "
                                  f"validated {from_files[spec.name]!r} (params-file sections matched differently "
                                  f"from rclpy)")
            if files and spec.default is None and given is None:
                raise ConfigError(f"{src}: missing required parameter '{spec.name}' ({spec.description}) for "
                                  f"node {self.fqn}")
        defaults = load_params_file(default_config_path())
        for spec in ALL_PARAMS:
            try:
                self.declare_parameter(spec.name, defaults[spec.name], _descriptor(spec))
            except ParameterException as exc:  # out of range or wrong type at start-up: said as the schema says it
                given = self._parameter_overrides.get(spec.name)
                if given is not None:
                    validate_value(spec.name, given.value, source="parameters")
                raise ConfigError(f"parameter {spec.name}: {exc}") from None
        # rclpy ignores overrides of undeclared names: refuse them, a typo must not pass silently (rclpy's
        # own parameters, and other nodes' in a section for every node ('/**:'), are not typos)
        declared = {s.name for s in ALL_PARAMS}
        unknown = sorted(n for n in self._parameter_overrides
                         if n not in declared and not is_ros_own(n) and n not in any_node)
        if unknown:
            raise ConfigError(f"unknown parameter(s) {', '.join(unknown)} (see hop_monitor_node --help)")
        params = validate_params({s.name: self.get_parameter(s.name).value for s in ALL_PARAMS},
                                 source="parameters")
        self.add_pre_set_parameters_callback(_coerce_numbers)
        self.truck = TruckDescription.from_params(params, source="parameters")
        self.params = params
        self.monitor = Monitor(self.truck, MonitorSettings.from_params(params))
        self.add_on_set_parameters_callback(self._on_set_parameters)

        # ---- inputs: each subscription gets its own profile object (ros.qos: rclpy applies
        # qos_overrides.* in place)
        # an input fixed by a parameter, or the grade from the IMU, has no subscription (input.*_source)
        self.observe_settings = ObserveSettings.from_params(params)  # observe.*, and the IMU's mount (imu.*)
        self._imu_grade = (ImuGrade(self.observe_settings.mount_rotation_xyzw)
                           if params["input.grade_source"] == "imu" else None)
        for channel in INPUTS:
            if channel.from_topic(params):
                self._subscribe(channel, params)
        self._input_topics = {ch.name: self.resolve_topic_name(ch.topic) for ch in INPUTS}
        if self._imu_grade is not None:
            self._input_topics["grade"] = self.resolve_topic_name(IMU_INPUT.topic) + " (imu)"

        # ---- outputs
        outputs = [_Output(ch, self.create_publisher(message_class(ch.msgtype), ch.topic, qos_profile(ch.qos)),
                           builder(ch.msgtype)) for ch in OUTPUTS]
        self._outputs = [o for o in outputs if o.rule is not Publish.ON_OBSERVATION]  # the cycle's
        self._observed_outputs = [o for o in outputs if o.rule is Publish.ON_OBSERVATION]  # the IMU timer's
        self._stamp = lambda: self.get_clock().now().to_msg()  # a header's stamp, read only when one is built
        self.last_result: CycleResult | None = None

        # ---- the IMU and the observed modes (observe.enabled): the tracker, its subscription and update timer
        self.tracker: ImuTracker | None = None
        self.imu_topic: str | None = None  # resolved, when watched
        self._observe_timer = None
        status_topics = dict(self._input_topics)
        if self.observe_settings.enabled:
            self.tracker = ImuTracker(self.observe_settings)
            self.imu_topic = status_topics[IMU_INPUT.name] = self.resolve_topic_name(IMU_INPUT.topic)
        if self.tracker is not None or self._imu_grade is not None:
            self._observe_group = MutuallyExclusiveCallbackGroup()
            self.create_subscription(message_class(IMU_INPUT.msgtype), IMU_INPUT.topic, self.feed_imu,
                                     **subscription_qos(IMU_INPUT.qos), callback_group=self._observe_group)
        if self.tracker is not None:
            self._observe_timer = self.create_timer(self.observe_settings.update_period_s, self._observe,
                                                    callback_group=self._observe_group)
        self._output_context = OutputContext(node_name=self.fqn, hardware_id=self.truck.id,
                                             input_topics=status_topics)
        if self.tracker is not None:
            self.tracker.update(self.now_s())  # "no IMU data on /imu" until the first message: the cycles say so
        self.timer = self.create_timer(1.0 / params["monitor.rate_hz"], self._tick)
        # a backward jump of the ROS clock (looped bag with /clock) resets filters and hysteresis now
        self._jump_handle = self.get_clock().create_jump_callback(
            JumpThreshold(min_forward=None, min_backward=Duration(seconds=-BACKWARD_JUMP_S), on_clock_change=True),
            post_callback=self._on_clock_jump)
        # ---- on sim time with no /clock the cycle timer never fires: a wall-clock watchdog says so
        self._clock_sub = None
        self._clock_seen = time.monotonic()  # steady time of the last /clock (or of the start of the wait)
        self._clock_missing_since: float | None = None  # steady time the warning went out, None: not missing
        self._clock_outputs_stale = False  # the watchdog has published verdict STALE and NaN margins
        self._clock_watchdog = self.create_timer(CLOCK_WATCHDOG_PERIOD_S, self._check_clock,
                                                 clock=Clock(clock_type=ClockType.STEADY_TIME))
        self.get_logger().info(
            f"monitoring truck '{self.truck.id}' at {params['monitor.rate_hz']:g} Hz, zeta_SM "
            f"{params['monitor.zeta_sm']:g}; inputs "
            + ", ".join(topic if ch.from_topic(params) or ch.name == "grade" and self._imu_grade is not None
                        else f"{ch.name} fixed at {params[ch.fixed_param]:g}"
                        for ch, topic in zip(INPUTS, self._input_topics.values())) + "; "
            f"{params['estimator.backend']} input filters; "
            + (f"observed modes from {self.imu_topic} every {self.observe_settings.update_period_s:g} s "
               f"({self.observe_settings.window_s:g} s window)" if self.tracker is not None else
               "observed modes off (observe.enabled false)"))

    def _coerce_overrides(self) -> None:
        """Our parameters' start-up values (params files, -p, constructor overrides) in their declared type."""
        for name, p in list(self._parameter_overrides.items()):
            self._parameter_overrides[name] = _as_declared_type(p)

    # ------------------------------------------------------------ time and inputs
    def now_s(self) -> float:
        return self.get_clock().now().nanoseconds * 1e-9

    def _subscribe(self, channel: InputChannel, params: dict[str, Any]) -> None:
        """The input's subscription, in the message form its type parameter selects; its reading is
        converted to SI with the unit its unit parameter names."""
        form, to_si, name = channel.form(params), channel.converter(params), channel.name
        if form.stamped:
            def on_message(msg) -> None:
                self._feed_stamped(name, form.stamp_s(msg), to_si(form.reading(msg)))
        else:
            def on_message(msg) -> None:
                self._feed_now(name, to_si(form.reading(msg)))
        self.create_subscription(message_class(form.msgtype), channel.topic, on_message,
                                 **subscription_qos(channel.qos))

    def _feed_now(self, name: str, value: float) -> None:
        now = self.now_s()
        self.monitor.feed(name, now, value, now)
        if name == "speed" and self._imu_grade is not None:
            self._imu_grade.feed_speed(now, value)

    def _feed_stamped(self, name: str, stamp_s: float, value: float) -> None:
        """``stamp_s``: header.stamp in seconds; 0 (unset) means the time of receipt."""
        now = self.now_s()
        stamp_s = stamp_s if stamp_s > 0 else now
        self.monitor.feed(name, stamp_s, value, now)
        if name == "speed" and self._imu_grade is not None:
            self._imu_grade.feed_speed(stamp_s, value)

    def feed_imu(self, msg) -> None:
        """One sensor_msgs/Imu to the tracker (stamp: header.stamp, 0 = the time of receipt). It judges the
        sample (non-finite, out of range, out of order: counted, shown in the observed status); nothing of it
        reaches the margin path."""
        stamp_s = MessageForm.stamp_s(msg)
        a, w = msg.linear_acceleration, msg.angular_velocity
        now = self.now_s()
        stamp_s = stamp_s if stamp_s > 0 else now
        if self.tracker is not None:
            self.tracker.feed(stamp_s, (a.x, a.y, a.z), (w.x, w.y, w.z))
        if self._imu_grade is not None:  # input.grade_source: imu (monitor.imu_grade)
            g = self._imu_grade.feed_imu(stamp_s, (a.x, a.y, a.z))
            if g is not None:
                self.monitor.feed("grade", g.stamp_s, g.grade_rad, now)

    # ------------------------------------------------------------ parameters
    def _on_set_parameters(self, changes: Sequence[rclpy.parameter.Parameter]) -> SetParametersResult:
        updates: dict[str, Any] = {}
        for p in changes:
            if p.name not in {s.name for s in ALL_PARAMS}:
                continue  # use_sim_time, qos overrides: rclpy's own
            if p.name not in LIVE:
                return SetParametersResult(successful=False, reason=f"{p.name} is read-only while the node runs")
            try:
                value = validate_value(p.name, p.value)
            except ConfigError as exc:
                return SetParametersResult(successful=False, reason=str(exc))
            updates[p.name] = value
        if updates:
            settings = MonitorSettings.from_params({**self.params, **updates})
            self.params.update(updates)
            self.monitor.update_settings(**{k: getattr(settings, k) for k in settings.__dataclass_fields__})
            self.get_logger().info("parameters changed: " + ", ".join(f"{k}={v}" for k, v in updates.items()))
        return SetParametersResult(successful=True)

    def _on_clock_jump(self, jump) -> None:
        if jump.delta.nanoseconds < 0:
            self.monitor.clock_jumped_back(self.now_s())
            self.timer.reset()
            if self.tracker is not None:  # a new window: the old one's stamps would reject every new sample
                self.tracker.clock_jumped_back()
                self.tracker.update(self.now_s())
                self._observe_timer.reset()
            self.get_logger().warning(f"clock jumped back {-jump.delta.nanoseconds * 1e-9:.2f} s: filters and "
                                      "hysteresis reset")

    # ------------------------------------------------------------ cycle
    def _tick(self) -> None:
        if self._final_sent:  # stopped: the final STALE is the last word (a timer due meanwhile publishes nothing)
            return
        self.run_cycle(self.now_s())

    def run_cycle(self, now_s: float) -> CycleResult:
        """One margin cycle at ``now_s``: step the monitor, hand the tracker the predicted modes (a cycle with
        a verdict), attach the latest observed modes, publish every output by its rule."""
        r = self.monitor.step(now_s)
        tracker = self.tracker
        if tracker is not None:
            tracker.feed_cycle(r)  # its predicted modes, when due (as the replay's observe_recording)
            r.observed = tracker.latest
        self.last_result = r
        self.publish_result(r)
        return r

    def _observe(self) -> None:
        """The observed-modes timer: identify the window's modes, publish ~/observed_modes (every update)."""
        if self._final_sent:
            return
        self.publish_observed(self.tracker.update(self.now_s()))

    def publish_observed(self, o: ObservedModes) -> None:
        ctx, stamp = self._output_context, self._stamp
        for out in self._observed_outputs:
            out.publish(out.build(out.value(o, ctx), stamp))

    def publish_result(self, r: CycleResult) -> None:
        """Every output by its publish rule (monitor.channels.Publish)."""
        ctx, stamp = self._output_context, self._stamp
        for out in self._outputs:
            rule = out.rule
            if rule is _EVERY_CYCLE:
                out.publish(out.build(out.value(r, ctx), stamp))
            elif rule is _ON_CHANGE:
                value = out.value(r, ctx)
                if value != out.last:
                    out.publish(out.build(value, stamp))
                    out.last = value
            elif out.throttle.due(r, self.monitor.settings.diagnostics_period_s):  # Publish.THROTTLED
                out.publish(out.build(out.value(r, ctx), stamp))

    def _publish_stale_values(self, *, again: bool) -> None:
        """The held outputs' "no current value" (messages.STALE_VALUES: NaN numbers, verdict STALE); an
        on-change output already saying it is published again only if ``again``."""
        for out in self._outputs:
            value = STALE_VALUES.get(out.channel.msgtype, None)
            if value is None or (out.channel.publish is Publish.ON_CHANGE and out.last == value and not again):
                continue
            out.publisher.publish(out.build(value, self._stamp))
            out.last = value

    def publish_final_stale(self, how: str = "(node destroyed)") -> None:
        """Last word before exit, once: every status the node publishes (power hop and each input) again as
        STALE, "monitor stopped <how>", numeric key-values cleared to "nan"; verdict STALE, NaN margins."""
        if self._final_sent:
            return
        self._final_sent = True
        self.timer.cancel()  # no cycle after the last word: a late subscriber must see STALE, not a verdict
        self._clock_watchdog.cancel()
        if self._observe_timer is not None:
            self._observe_timer.cancel()  # nor an observed-modes update
        r, ctx = self.last_result, self._output_context
        for out in self._outputs:
            if out.channel.msgtype != DIAGNOSTIC_ARRAY:
                continue
            if r is not None:
                statuses = [(name, values) for name, _, _, _, values in out.channel.value(r, ctx)]
            else:  # stopped before the first cycle
                statuses = [(status_name(self.fqn, "power hop"), {})] + [
                    (status_name(self.fqn, f"input {topic}"), {}) for topic in self._input_topics.values()]
                if self.tracker is not None:
                    statuses.append((status_name(self.fqn, "observed modes"), {}))
            out.publisher.publish(out.build([(name, DiagnosticLevel.STALE, stopped_message(how),
                                              self.truck.id, cleared_values(values)) for name, values in statuses],
                                            self._stamp))
        self._publish_stale_values(again=True)
        for out in self._outputs:  # the held state (latched verdict, statuses): let subscribers have it
            if out.channel.publish is not Publish.EVERY_CYCLE:
                out.publisher.wait_for_all_acked(Duration(seconds=0.5))

    def destroy_node(self) -> None:
        """Destroying the node (shutdown, a test, a launch stop) publishes the final STALE statuses first."""
        if not self._final_sent and getattr(self, "_outputs", None):
            try:
                if self.context.ok():
                    self.publish_final_stale()
            except Exception as exc:  # noqa: BLE001 -- the context may be going down: still destroy
                self.get_logger().debug(f"final STALE not published: {exc}")
        super().destroy_node()

    # ------------------------------------------------------------ no /clock on sim time
    def _on_clock_msg(self, _msg: ClockMsg) -> None:
        self._clock_seen = time.monotonic()
        if self._clock_missing_since is not None:
            self._clock_missing_since = None
            self.get_logger().info("/clock received again")
        self._clock_back()

    def _clock_back(self) -> None:
        """Cycles run again: the next one publishes its diagnostics at once (replacing the no-/clock STALE
        status); its verdict differs from the watchdog's STALE (the verdict output's last value), so it is
        republished."""
        if self._clock_outputs_stale:
            self._clock_outputs_stale = False
            for out in self._outputs:
                if out.throttle is not None:
                    out.throttle = DiagnosticsThrottle()

    def _publish_clock_stale(self) -> None:
        """No /clock: no cycle can replace the last outputs, so say STALE instead of holding them: the latched
        verdict STALE (if it is not already) and NaN margins and max_safe_speed, once per outage."""
        if self._clock_outputs_stale:
            return
        self._clock_outputs_stale = True
        self._publish_stale_values(again=False)

    def _check_clock(self) -> None:
        """Steady-clock timer: with use_sim_time and no /clock for CLOCK_TIMEOUT_S wall seconds the cycle
        timer (on the ROS clock) cannot fire; publish a STALE status saying so every period, the verdict STALE
        and NaN margins once, and warn, rather than fall silent with the last verdict latched."""
        sim = self.get_parameter("use_sim_time").value is True
        now = time.monotonic()
        first, self._clock_checked = not getattr(self, "_clock_checked", False), True
        if not sim:
            if self._clock_sub is not None:
                self.destroy_subscription(self._clock_sub)
                self._clock_sub = None
            self._clock_missing_since = None
            self._clock_back()  # on wall time the cycle timer runs: nothing else to do
            return
        if self._clock_sub is None:  # our own view of /clock: rclpy's TimeSource does not say when one came
            self._clock_sub = self.create_subscription(ClockMsg, "/clock", self._on_clock_msg, CLOCK_QOS)
            # on sim time from the start: waiting since the start; switched on later: from now
            self._clock_seen = min(self._clock_seen, now) if first else now
        quiet = now - self._clock_seen
        if quiet < CLOCK_TIMEOUT_S:
            return
        text = no_clock_text(quiet)
        if self._clock_missing_since is None:
            self.get_logger().warning(f"{text}: no verdict cycles run until /clock arrives; verdict STALE")
            self._clock_missing_since = -math.inf
            self._publish_clock_stale()
        if now - self._clock_missing_since < max(self.monitor.settings.diagnostics_period_s, CLOCK_WATCHDOG_PERIOD_S):
            return
        self._clock_missing_since = now
        status = (status_name(self.fqn, "power hop"), DiagnosticLevel.STALE, f"STALE: {text}", self.truck.id,
                  {"margin": "nan", "use_sim_time": "true", "seconds_without_clock": f"{quiet:.1f}"})
        statuses = [status]
        if self.tracker is not None:  # no update runs either (its timer is on the ROS clock): say so, do not keep a level
            statuses.append((status_name(self.fqn, "observed modes"), DiagnosticLevel.STALE, f"STALE: {text}",
                             self.truck.id, {"state": "STALE", "seconds_without_clock": f"{quiet:.1f}"}))
        for out in self._outputs:
            if out.channel.msgtype == DIAGNOSTIC_ARRAY:
                out.publisher.publish(diagnostic_array(statuses, self._stamp()))


def spin_until_signal(node: Node, executor: SingleThreadedExecutor, stop: Callable[[], bool]) -> None:
    while rclpy.ok(context=node.context) and not stop():
        executor.spin_once(timeout_sec=0.1)


USAGE = """usage: hop_monitor_node [-h] [--ros-args [--params-file FILE] [-p NAME:=VALUE] [-r FROM:=TO] ...]

Power-hop monitor node (node name hop_monitor). Subscribes to speed (m/s), grade (%), payload (t);
publishes ~/margin, ~/robust_margin, ~/verdict (latched), ~/modes, ~/max_safe_speed, /diagnostics.
With observe.enabled (default true) it also watches the frame IMU on imu (sensor_msgs/Imu, /imu unless
remapped; its mount: imu.*) and publishes the modes it observes beside the model's on ~/observed_modes
every observe.update_period_s, and an "observed modes" status on /diagnostics (ERROR hop detected,
WARN model out of calibration). A bad IMU message is counted there, never used for the margin.
Every argument but -h/--help is a ROS argument and goes after --ros-args; anything else (a params
file or -p before --ros-args, after a closing --, a stray word) is refused with exit 2.
The params files together must describe the whole truck (every truck.* field; monitor.* and
input.* may be omitted); without one the reference 250-ton truck of config/reference_truck.yaml
is monitored. Several --params-file are layered as rcl layers them: a later file's value replaces
an earlier one for the same section; sections apply in the order their keys first appear.

Which sections apply: the node's fully qualified name (/hop_monitor, /truck7/hop_monitor under
-r __ns:=/truck7, /mon under -r __node:=mon) against each section key, as rcl/rclpy match
them: '/' is prepended, '/*' stands for one name and '/**' for any namespace.
  hop_monitor: or /hop_monitor:      the node in the root namespace only
  /truck7/hop_monitor:               that fully qualified name (as `ros2 param dump` writes it)
  truck7: hop_monitor: (nested)      the same, /truck7/hop_monitor
  /**/hop_monitor:                   a node named hop_monitor in any namespace
  /truck7/*:   /**/*:   /**:         any node in /truck7; any node anywhere
Each file needs a section that applies to the node (else: refused, exit 2); unknown names are
refused except in '/**:'-like sections meant for every node; rclpy's own parameters
(use_sim_time, start_type_description_service, qos_overrides.*) are accepted, so a dump loads back.

Parameters (NAME, range, live or read-only):
"""


# how to give, after --ros-args, what was given before it
_ROS_FORM = {"--params-file": "--params-file FILE", "-p": "-p NAME:=VALUE", "--param": "-p NAME:=VALUE",
             "-r": "-r FROM:=TO", "--remap": "-r FROM:=TO", "--log-level": "--log-level LEVEL",
             "-e": "-e ENCLAVE", "--enclave": "-e ENCLAVE"}


def non_ros_args(args: Sequence[str]) -> list[str]:
    """The arguments after the program name that are not ROS arguments (outside ``--ros-args ... --``), as
    rcl splits them (rclpy.utilities.remove_ros_args); if rcl refuses the ROS arguments themselves, the same
    split by the ``--ros-args`` / ``--`` markers (rclpy.init then says what is wrong with them)."""
    try:
        return list(remove_ros_args(list(args)))[1:]
    except Exception:  # noqa: BLE001 -- malformed ROS arguments, an unreadable params file: reported later
        out, inside = [], False
        for a in args[1:]:
            if a == "--ros-args":
                inside = True
            elif inside and a == "--":
                inside = False
            elif not inside:
                out.append(a)
        return out


def unexpected_argument_error(arg: str) -> str:
    """One line for an argument the node does not take (it takes none outside --ros-args but -h/--help)."""
    form = _ROS_FORM.get(arg.split("=", 1)[0], "--params-file FILE -p NAME:=VALUE -r FROM:=TO")
    return (f"hop_monitor_node: error: unexpected argument '{arg}' (ROS arguments go after --ros-args: "
            f"hop_monitor_node --ros-args {form})")


def params_files(args: Sequence[str]) -> list[str]:
    """The --params-file arguments of a ROS command line (inside --ros-args), in order."""
    return ros_params_files(args)


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point: ``hop_monitor_node [--ros-args --params-file F -p name:=value -r from:=to]``."""
    args = list(sys.argv if argv is None else argv)
    own = non_ros_args(args)
    if any(a in ("-h", "--help") for a in own):
        sys.stdout.write(USAGE + "\n".join(f"  {p.name:40s} {p.range_text():28s} "
                                            f"{'live' if not p.read_only else 'read-only':9s} {p.description}"
                                            for p in ALL_PARAMS) + "\n")
        return 0
    if own:  # a forgotten --ros-args, a typo, a stray word: refused, not silently left unused
        sys.stderr.write(unexpected_argument_error(own[0]) + "\n")
        return 2
    # readable, well-formed params files (one line if not); which sections apply, and their values, the
    # node checks once it knows its fully qualified name (remaps: -r __ns:=..., -r __node:=...)
    try:
        for f in params_files(args):
            read_params_file(f)
    except ConfigError as exc:
        sys.stderr.write(f"hop_monitor_node: error: {exc}\n")
        return 2
    stopping: list[str] = []

    def _on_signal(signum, _frame):
        stopping.append(signal.Signals(signum).name)

    try:
        rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    except Exception as exc:  # rcl refuses the command line (bad remap, unparsable params file...)
        sys.stderr.write(f"hop_monitor_node: error: ROS arguments refused: {str(exc).splitlines()[0]}\n")
        return 2
    signal.signal(signal.SIGINT, _on_signal)
    signal.signal(signal.SIGTERM, _on_signal)
    node = None
    try:
        node = HopMonitorNode(global_args=args)
        gc.freeze()  # start-up objects live forever: keep them out of the collector's full passes
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        spin_until_signal(node, executor, lambda: bool(stopping))
        node.publish_final_stale(f"(node stopped by {stopping[0]})" if stopping else "(context shut down)")
        executor.spin_once(timeout_sec=0.05)
        return 0
    except ConfigError as exc:
        sys.stderr.write(f"hop_monitor_node: error: {exc}\n")
        return 2
    except (KeyboardInterrupt, ExternalShutdownException):
        return 0
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()


if __name__ == "__main__":
    sys.exit(main())
