"""Reading a bag's inputs (no ROS imports): every input of ``monitor.INPUTS`` from its topic, in the message
form the parameters select, converted to SI by the input's own conversion -- as columns, in receive order.

Float64 payloads are decoded all at once (a columnar fast path); other forms message by message through
``MessageForm.reading``. Conversions run per message through ``InputChannel.converter`` except where an
array twin of the same conversion exists (``_ARRAY_CONVERSIONS``, bit for bit equal).
"""

from __future__ import annotations

import gc
import sys
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Mapping

import numpy as np

from ..errors import BagError, ConfigError
from ..model.operating_point import grade_percent_to_rad
from ..monitor import INPUT_NAMES, INPUTS, InputChannel, MessageForm, grade_to_rad, payload_to_kg
from .messages import TYPESTORE
from .storage import open_reader
from .topics import DEFAULT_INPUT_TOPICS

__all__ = ["InputMessages", "read_inputs", "to_si", "gc_paused"]


@dataclass(frozen=True)
class InputMessages:
    """A bag's input messages in receive order, column by column (SI values)."""

    which: np.ndarray  # (n,) index into monitor.INPUTS
    receive_ns: np.ndarray  # (n,) int64 bag timestamps: when the recorder (or the node) got it
    stamp_s: np.ndarray  # (n,) header stamp of stamped forms (s), NaN for unstamped ones (or a zero stamp)
    value_si: np.ndarray  # (n,) m/s, rad, kg
    connection: np.ndarray  # (n,) index into ``topics``
    topics: tuple[tuple[str, str], ...]  # (topic, msgtype) per connection
    raw: list[bytes]  # the CDR bytes as recorded

    def __len__(self) -> int:
        return int(self.which.size)


@contextmanager
def gc_paused():
    """The replay allocates a few objects per message and per cycle and frees none of them until the
    end: the cyclic collector would re-scan them over and over (it doubled the replay's run time)."""
    was = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        if was:
            gc.enable()


# ---------------------------------------------------------------- decoding
def _float64_values(raws: list[bytes]) -> np.ndarray | None:
    """std_msgs/Float64 payloads at once: 4-byte little-endian CDR header, then the float64.
    None if any message has another layout (then each is deserialised)."""
    if not raws or set(map(len, raws)) != {12}:
        return None
    buf = np.frombuffer(b"".join(raws), dtype=np.uint8).reshape(-1, 12)
    if not (np.all(buf[:, 0] == 0) and np.all(buf[:, 1] == 1)):
        return None
    return buf[:, 4:].copy().view("<f8").ravel()


def _decode(raws: list[bytes], form: MessageForm) -> tuple[np.ndarray, np.ndarray]:
    """(reading, header stamp s or NaN) of each message of one connection of ``form``."""
    if form.msgtype == "std_msgs/msg/Float64" and form.value_field == "data" and not form.stamped:
        fast = _float64_values(raws)
        if fast is not None:
            return fast, np.full(fast.size, np.nan)
    value, stamp = np.empty(len(raws)), np.full(len(raws), np.nan)
    for k, raw in enumerate(raws):
        msg = TYPESTORE.deserialize_cdr(raw, form.msgtype)
        value[k] = form.reading(msg)
        if form.stamped:
            st = form.stamp_s(msg)
            if st:  # an unset (zero) stamp: the time of receipt
                stamp[k] = st
    return value, stamp


# ---------------------------------------------------------------- conversion to SI
def _tonnes_to_kg(t: np.ndarray) -> np.ndarray:
    """``payload_to_kg(t, "tonnes")`` on finite readings, with ``units.reading_to_si``'s overflow rule (a finite
    reading stays finite: 1e306 t is out of range, not inf)."""
    with np.errstate(over="ignore"):
        kg = t * 1000.0
    return np.where(np.isfinite(kg), kg, np.copysign(sys.float_info.max, kg))


# array twins of monitor.units conversions, (conversion, unit) -> function of the finite readings;
# each equal bit for bit to reading_to_si(conversion, x, unit) (test_bags checks it)
_ARRAY_CONVERSIONS: Mapping[tuple[Callable, str], Callable[[np.ndarray], np.ndarray]] = {
    (grade_to_rad, "percent"): grade_percent_to_rad,  # docs/model.md eq. 2.1; atan is finite
    (grade_to_rad, "radians"): lambda x: x,
    (payload_to_kg, "tonnes"): _tonnes_to_kg,
    (payload_to_kg, "kg"): lambda x: x,
}


def to_si(channel: InputChannel, params: Mapping[str, Any], readings: np.ndarray) -> np.ndarray:
    """An input's readings (its unit, from ``params``) in SI: ``channel.converter(params)`` per reading, or its
    array twin; NaN and +-inf stay as they are (``units.reading_to_si``)."""
    if channel.to_si is None:
        return readings
    twin = _ARRAY_CONVERSIONS.get((channel.to_si, channel.unit(params)))
    if twin is None:
        convert = channel.converter(params)
        return np.array([convert(x) for x in readings], dtype=np.float64)
    finite = np.isfinite(readings)
    return np.where(finite, twin(np.where(finite, readings, 0.0)), readings)


# ---------------------------------------------------------------- reading
def read_inputs(path: str | Path, params: Mapping[str, Any], topics: Mapping[str, str] | None = None
                ) -> tuple[InputMessages, dict[str, Any]]:
    """All input messages of a bag in bag-time order, converted to SI; raises BagError naming the problem.
    ``topics``: input name -> topic, for inputs not on their default topic (``topics.DEFAULT_INPUT_TOPICS``)."""
    with gc_paused():  # half a million small tuples, none of them garbage
        return _read_inputs(Path(path), params, topics)


def _read_inputs(path: Path, params: Mapping[str, Any], topics: Mapping[str, str] | None
                 ) -> tuple[InputMessages, dict[str, Any]]:
    unknown = set(topics or {}) - set(INPUT_NAMES)
    if unknown:
        raise ConfigError(f"topics for {', '.join(sorted(unknown))}: the inputs are {', '.join(INPUT_NAMES)}")
    topics = {**DEFAULT_INPUT_TOPICS, **(topics or {})}
    forms = {ch.name: ch.form(params) for ch in INPUTS}
    reader = open_reader(path)
    try:
        if reader.message_count == 0:
            raise BagError(f"{path}: bag is empty (no messages)")
        by_topic = {c.topic: c for c in reader.connections}
        conns = {}  # connection id -> (input, connection)
        read = [ch for ch in INPUTS if ch.from_topic(params)]  # fixed, or from the IMU: not read (input.*_source)
        if not read:
            raise ConfigError("no input is read from its topic (input.*_source): nothing in the bag to replay; "
                              "read at least one from its topic")
        for ch in read:
            topic, want = topics[ch.name], forms[ch.name].msgtype
            conn = by_topic.get(topic)
            if conn is None:
                raise BagError(f"{path}: missing topic {topic} ({ch.name} input); bag has "
                               f"{', '.join(sorted(by_topic)) or 'no topics'}")
            if conn.msgtype != want:
                raise BagError(f"{path}: topic {topic} has type {conn.msgtype}, expected {want}"
                               + (f" (see {ch.type_param})" if ch.type_param else ""))
            conns[conn.id] = (ch, conn)
        order = list(conns)
        seen: list[tuple] = []
        try:
            seen.extend(reader.messages(connections=[c for _, c in conns.values()]))
        except Exception as exc:
            raise BagError(f"{path}: bag is truncated or corrupt after {len(seen)} messages "
                           f"({type(exc).__name__})") from None
        msg_conns, stamps_ns, raws = (list(col) for col in zip(*seen)) if seen else ([], [], [])
        ids = [c.id for c in msg_conns]
        del seen, msg_conns
        info = {"path": str(path), "start_ns": reader.start_time, "end_ns": reader.end_time,
                "message_count": reader.message_count, "topics": {ch.name: c.topic for ch, c in conns.values()}}
    finally:
        reader.close()
    slot = np.zeros(max(order) + 1, dtype=np.int64)
    slot[order] = np.arange(len(order))
    connection = slot[np.array(ids, dtype=np.int64)] if ids else np.zeros(0, dtype=np.int64)
    receive_ns = np.array(stamps_ns, dtype=np.int64)
    value, stamp = np.empty(connection.size), np.full(connection.size, np.nan)
    for k, cid in enumerate(order):
        ch, conn = conns[cid]
        sel = np.flatnonzero(connection == k)
        try:
            readings, stamp[sel] = _decode([raws[i] for i in sel], forms[ch.name])
        except Exception as exc:
            raise BagError(f"{path}: topic {conn.topic}: a message does not decode as {conn.msgtype} "
                           f"({type(exc).__name__})") from None
        value[sel] = to_si(ch, params, readings)
    which = np.array([INPUTS.index(conns[cid][0]) for cid in order], dtype=np.int64)[connection] \
        if connection.size else connection
    by_time = np.argsort(receive_ns, kind="stable")  # stable: keeps storage order for equal stamps
    return InputMessages(which[by_time], receive_ns[by_time], stamp[by_time], value[by_time], connection[by_time],
                         tuple((conns[cid][1].topic, conns[cid][1].msgtype) for cid in order),
                         [raws[i] for i in by_time]), info
