"""Input estimation: one Kalman filter per input (no ROS imports), compiled with numba.

Each ``InputFilter`` takes time-stamped raw measurements (seconds of message
time) and keeps an estimate of the level (and, for speed, its rate). Inputs are
screened before they reach the filter: non-finite, out of range, out of order
or duplicated samples are rejected and counted; samples whose innovation is
beyond ``gate_sigma`` are gated out as outliers, unless a run of them all on
one side says the signal really stepped (payload loading/dumping), in which
case the filter re-starts at the new level.

Two backends run the same screened filter (``estimator.backend``):

* ``filterpy`` (the node's default): the Kalman predict and update are filterpy's
  ``KalmanFilter`` with filterpy's ``Q_discrete_white_noise``, ~30 us a sample;
* ``compiled`` (the offline replay's default): filterpy's equations (predict
  ``x = F x``, ``P = F P F' + Q``; Joseph-form update) written out for the 1- and
  2-state models and compiled with numba, well under a microsecond a sample, and
  a whole-bag pass (``run_filters``).

Screening, step detection and the forward prediction to a cycle's time are one
set of compiled functions on one state array that both backends use, so they
reject the same samples and their estimates agree to rounding
(``test/test_estimator.py``, and every shipped bag in ``test/test_bags.py``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from ..model.params import ESTIMATOR_BACKENDS

__all__ = ["FilterConfig", "InputFilter", "FilterpyInputFilter", "BACKENDS", "make_filter", "Sample", "SPEED",
           "GRADE", "PAYLOAD", "REJECT_REASONS", "run_filters", "feed_and_sample", "SAMPLE_FIELDS", "COUNT_FIELDS"]

REJECT_REASONS = ("non_finite", "out_of_range", "out_of_order", "duplicate", "outlier", "future_stamp")
COUNT_FIELDS = ("accepted", "steps") + REJECT_REASONS  # the int64 counters of one filter, in order
SAMPLE_FIELDS = ("value", "rate", "std", "age_s", "arrival_rate_hz")  # what ``sample`` gives, in order
FUTURE_TOLERANCE_S = 0.5  # a stamp further ahead of the receive time than this is rejected
ARRIVALS = 50  # accepted stamps kept for the arrival-rate estimate
MAX_STEP_COUNT = 16


@dataclass(frozen=True)
class FilterConfig:
    """Noise model and screening for one input, in that input's SI unit."""

    name: str
    unit: str
    meas_std: float  # measurement noise (1 sigma)
    process_std: float  # random-walk std per sqrt(s) of the level (or of the rate, with_rate)
    lo: float  # valid range of a raw sample
    hi: float
    with_rate: bool = False  # state (level, rate) instead of (level,)
    gate_sigma: float = 5.0  # innovation gate, in innovation std
    step_sigma: float = 3.0  # a step: this many consecutive samples beyond step_sigma, one sign
    step_count: int = 8
    max_gap_s: float = 5.0  # a longer gap re-starts the filter at the next sample

    def as_array(self, hi: float | None = None) -> np.ndarray:
        """The compiled functions' view (layout ``_C_*``)."""
        if not 1 <= self.step_count <= MAX_STEP_COUNT:
            raise ValueError(f"step_count {self.step_count} outside 1..{MAX_STEP_COUNT}")
        return np.array([self.meas_std, self.process_std, self.lo, self.hi if hi is None else hi,
                         float(self.with_rate), self.gate_sigma, self.step_sigma, float(self.step_count),
                         self.max_gap_s])


SPEED = FilterConfig("speed", "m/s", meas_std=0.15, process_std=0.6, lo=-1.0, hi=60.0, with_rate=True,
                     step_count=6)
GRADE = FilterConfig("grade", "rad", meas_std=0.005, process_std=0.01, lo=-0.6, hi=0.6, step_count=6)
PAYLOAD = FilterConfig("payload", "kg", meas_std=5000.0, process_std=300.0, lo=-25_000.0, hi=2.0e6,
                       step_count=8)


@dataclass(frozen=True)
class Sample:
    """The filter's view at one time: level, rate (0 without), their std, sample age."""

    value: float
    rate: float
    std: float
    age_s: float
    arrival_rate_hz: float = 0.0  # accepted samples per second over the last ARRIVALS


# config array layout
_C_MEAS, _C_PROC, _C_LO, _C_HI, _C_RATE, _C_GATE, _C_STEP_SIGMA, _C_STEP_COUNT, _C_MAX_GAP = range(9)
# state array layout: flags and times, the estimate, the step-detection ring, the arrival ring
(_S_INIT, _S_X0, _S_X1, _S_P00, _S_P01, _S_P11, _S_T_LAST, _S_T_ACCEPT, _S_Z_LAST, _S_N_RECENT, _S_RECENT_HEAD,
 _S_N_ARR, _S_ARR_HEAD) = range(13)
_S_RECENT_Z = 13
_S_RECENT_NU = _S_RECENT_Z + MAX_STEP_COUNT
_S_ARR = _S_RECENT_NU + MAX_STEP_COUNT
STATE_SIZE = _S_ARR + ARRIVALS
# counter indices (COUNT_FIELDS)
_N_ACCEPTED, _N_STEPS = 0, 1
ACCEPTED = -1  # ``feed`` return code of an accepted sample; otherwise the REJECT_REASONS index
_R_NON_FINITE, _R_OUT_OF_RANGE, _R_OUT_OF_ORDER, _R_DUPLICATE, _R_OUTLIER, _R_FUTURE = range(6)


@njit(cache=True)
def _reset(st):
    st[:] = 0.0


@njit(cache=True)
def _start(st, cfg, t, z):
    """(Re)start at level z: level variance = measurement variance, rate unknown (5 process std)."""
    st[_S_INIT] = 1.0
    st[_S_X0], st[_S_X1] = z, 0.0
    st[_S_P00], st[_S_P01] = cfg[_C_MEAS] ** 2, 0.0
    st[_S_P11] = (5.0 * cfg[_C_PROC]) ** 2 if cfg[_C_RATE] > 0.0 else 0.0
    st[_S_T_LAST] = st[_S_T_ACCEPT] = t
    st[_S_Z_LAST] = z
    st[_S_N_RECENT] = st[_S_RECENT_HEAD] = 0.0


@njit(cache=True)
def _predicted_p00(st, cfg, dt):
    """P[0,0] of F P F' + Q after dt (filterpy Q_discrete_white_noise(2, dt, q) with a rate)."""
    q = cfg[_C_PROC] ** 2
    if cfg[_C_RATE] > 0.0:
        return st[_S_P00] + 2.0 * dt * st[_S_P01] + dt * dt * st[_S_P11] + q * 0.25 * dt**4
    return st[_S_P00] + q * dt


@njit(cache=True)
def _predict(st, cfg, dt):
    """x = F x, P = F P F' + Q; F = [[1, dt], [0, 1]] and Q = q [[dt^4/4, dt^3/2], [dt^3/2, dt^2]]
    with a rate, else F = 1 and Q = q dt (random walk)."""
    q = cfg[_C_PROC] ** 2
    p00 = _predicted_p00(st, cfg, dt)
    if cfg[_C_RATE] > 0.0:
        st[_S_X0] += dt * st[_S_X1]
        st[_S_P01] = st[_S_P01] + dt * st[_S_P11] + q * 0.5 * dt**3
        st[_S_P11] = st[_S_P11] + q * dt * dt
    st[_S_P00] = p00


@njit(cache=True)
def _correct(st, cfg, z):
    """Update with H = [1, 0]: K = P H' / S, x += K y, Joseph form P = (I-KH) P (I-KH)' + K R K'."""
    r = cfg[_C_MEAS] ** 2
    p00, p01, p11 = st[_S_P00], st[_S_P01], st[_S_P11]
    s = p00 + r
    k0, k1 = p00 / s, p01 / s
    y = z - st[_S_X0]
    st[_S_X0] += k0 * y
    st[_S_P00] = (1.0 - k0) * p00 * (1.0 - k0) + k0 * r * k0
    if cfg[_C_RATE] > 0.0:
        st[_S_X1] += k1 * y
        st[_S_P01] = -(1.0 - k0) * p00 * k1 + (1.0 - k0) * p01 + k0 * r * k1
        st[_S_P11] = (k1 * p00 - p01) * k1 - k1 * p01 + p11 + k1 * r * k1


@njit(cache=True)
def _stepped(st, cfg):
    """The last step_count normalised innovations all beyond step_sigma, one sign."""
    n = int(cfg[_C_STEP_COUNT])
    if int(st[_S_N_RECENT]) < n:
        return False
    s = cfg[_C_STEP_SIGMA]
    up = down = True
    for i in range(n):
        nu = st[_S_RECENT_NU + i]
        up = up and nu > s
        down = down and nu < -s
    return up or down


@njit(cache=True)
def _median_recent(st, cfg):
    n = int(cfg[_C_STEP_COUNT])
    z = np.sort(st[_S_RECENT_Z:_S_RECENT_Z + n].copy())
    return z[n // 2] if n % 2 else (z[n // 2 - 1] + z[n // 2]) / 2.0


@njit(cache=True)
def _accept(st, cnt, t):
    cnt[_N_ACCEPTED] += 1
    k = int(st[_S_ARR_HEAD])
    st[_S_ARR + k] = t
    st[_S_ARR_HEAD] = (k + 1) % ARRIVALS
    st[_S_N_ARR] = min(st[_S_N_ARR] + 1.0, float(ARRIVALS))
    return ACCEPTED


@njit(cache=True)
def screen(st, cfg, cnt, t, z, now):
    """Screening of one raw sample z at message time t (s), received at ``now`` (NaN: no future
    check), before any filter work: the REJECT_REASONS index (counted in ``cnt``), or -2 to go on.
    Both backends call it, so they reject exactly the same samples."""
    reason = -2
    if math.isfinite(now) and math.isfinite(t) and t > now + FUTURE_TOLERANCE_S:
        reason = _R_FUTURE
    elif not (math.isfinite(z) and math.isfinite(t)):
        reason = _R_NON_FINITE
    elif not (cfg[_C_LO] <= z <= cfg[_C_HI]):
        reason = _R_OUT_OF_RANGE
    elif st[_S_INIT] > 0.0 and t < st[_S_T_LAST]:
        reason = _R_OUT_OF_ORDER
    elif st[_S_INIT] > 0.0 and t == st[_S_T_LAST] and z == st[_S_Z_LAST]:
        reason = _R_DUPLICATE
    if reason >= 0:
        cnt[2 + reason] += 1
    return reason


@njit(cache=True)
def restarts(st, cfg, t):
    """The next accepted sample (re)starts the filter: none yet, or a gap longer than max_gap_s."""
    return st[_S_INIT] == 0.0 or t - st[_S_T_LAST] > cfg[_C_MAX_GAP]


@njit(cache=True)
def note_innovation(st, cfg, t, z, nu):
    """Record a predicted sample's normalised innovation nu; True when the recent run says the
    signal stepped (the filter then restarts at ``median_recent``)."""
    n = int(cfg[_C_STEP_COUNT])
    k = int(st[_S_RECENT_HEAD])
    st[_S_RECENT_Z + k], st[_S_RECENT_NU + k] = z, nu
    st[_S_RECENT_HEAD] = (k + 1) % n
    st[_S_N_RECENT] = min(st[_S_N_RECENT] + 1.0, float(n))
    st[_S_T_LAST] = t
    return _stepped(st, cfg)


@njit(cache=True)
def count_step(st, cnt, t):
    cnt[_N_STEPS] += 1
    return _accept(st, cnt, t)


@njit(cache=True)
def count_outlier(cnt):
    cnt[2 + _R_OUTLIER] += 1
    return _R_OUTLIER


@njit(cache=True)
def accept_corrected(st, cnt, t, z):
    """Book-keeping after the measurement update of an accepted sample."""
    st[_S_Z_LAST], st[_S_T_ACCEPT] = z, t
    return _accept(st, cnt, t)


@njit(cache=True)
def feed(st, cfg, cnt, t, z, now):
    """The compiled backend: one raw sample z at message time t (s), received at ``now`` (NaN: no
    future check). Returns ACCEPTED or the REJECT_REASONS index; counts it in ``cnt``."""
    reason = screen(st, cfg, cnt, t, z, now)
    if reason >= 0:
        return reason
    if restarts(st, cfg, t):
        _start(st, cfg, t, z)
        return _accept(st, cnt, t)
    _predict(st, cfg, t - st[_S_T_LAST])
    nu = (z - st[_S_X0]) / math.sqrt(st[_S_P00] + cfg[_C_MEAS] ** 2)  # normalised innovation
    if note_innovation(st, cfg, t, z, nu):
        # a real step (loading, dumping): restart at the level of the run
        _start(st, cfg, t, _median_recent(st, cfg))
        return count_step(st, cnt, t)
    if abs(nu) > cfg[_C_GATE]:
        return count_outlier(cnt)
    _correct(st, cfg, z)
    return accept_corrected(st, cnt, t, z)


@njit(cache=True)
def sample(st, cfg, now, out):
    """Estimate at ``now`` into out (SAMPLE_FIELDS), predicted forward from the last sample.
    False (out untouched) before any accepted sample."""
    if st[_S_INIT] == 0.0:
        return False
    dt = max(0.0, now - st[_S_T_LAST])
    rate = st[_S_X1] if cfg[_C_RATE] > 0.0 else 0.0
    out[0] = st[_S_X0] + rate * dt
    out[1] = rate
    out[2] = math.sqrt(max(_predicted_p00(st, cfg, dt), 0.0))
    out[3] = now - st[_S_T_ACCEPT]
    n = int(st[_S_N_ARR])
    first = st[_S_ARR + (int(st[_S_ARR_HEAD]) - n) % ARRIVALS]
    last = st[_S_ARR + (int(st[_S_ARR_HEAD]) - 1) % ARRIVALS]
    out[4] = (n - 1) / (last - first) if n > 1 and last > first else 0.0
    return True


@njit(cache=True)
def run_filters(states, cfgs, counts, which, stamp_s, value, receive_s, tick_s, tick_end, samples, have, snap):
    """The offline replay's estimation pass: messages (time-ordered; ``which`` = input index) fed
    with ``feed`` until each tick's ``tick_end`` index, then every input sampled at the tick.

    Writes samples[tick, input, SAMPLE_FIELDS], have[tick, input] and the counters snap[tick, input, :]."""
    k = 0
    for c in range(tick_s.shape[0]):
        while k < tick_end[c]:
            i = which[k]
            feed(states[i], cfgs[i], counts[i], stamp_s[k], value[k], receive_s[k])
            k += 1
        for i in range(states.shape[0]):
            have[c, i] = sample(states[i], cfgs[i], tick_s[c], samples[c, i])
            snap[c, i, :] = counts[i]


class InputFilter:
    """Screened, gated Kalman filter for one scalar input, compiled backend (state in numpy arrays).

    ``update`` feeds one raw sample, ``sample``/``sample_into`` give the estimate at a time; the
    screening, step detection and the state layout are shared with ``FilterpyInputFilter``."""

    backend = "compiled"

    def __init__(self, cfg: FilterConfig, *, hi: float | None = None) -> None:
        self.cfg = cfg
        self.hi = cfg.hi if hi is None else hi
        self.params = cfg.as_array(self.hi)
        self.state = np.zeros(STATE_SIZE)
        self.counts = np.zeros(len(COUNT_FIELDS), dtype=np.int64)
        self._out = np.zeros(len(SAMPLE_FIELDS))

    def reset(self) -> None:
        """Forget everything but the counters (a backward clock jump, a looped bag)."""
        _reset(self.state)

    @property
    def initialised(self) -> bool:
        return bool(self.state[_S_INIT])

    @property
    def accepted(self) -> int:
        return int(self.counts[_N_ACCEPTED])

    @property
    def steps(self) -> int:
        return int(self.counts[_N_STEPS])

    @property
    def rejected(self) -> dict[str, int]:
        return {r: int(c) for r, c in zip(REJECT_REASONS, self.counts[2:])}

    def update(self, t: float, z: float, now: float | None = None) -> str | None:
        """Feed one raw sample at message time ``t`` (s), received at ``now`` (s; None: no future-stamp
        check). Returns the reject reason or None."""
        code = feed(self.state, self.params, self.counts, float(t), float(z), math.nan if now is None else float(now))
        return None if code == ACCEPTED else REJECT_REASONS[code]

    def sample_into(self, now: float, out: np.ndarray) -> bool:
        """Estimate at ``now`` (s) into ``out`` (SAMPLE_FIELDS); False (out untouched) before any sample."""
        return bool(sample(self.state, self.params, float(now), out))

    def sample(self, now: float) -> Sample | None:
        """Estimate at ``now`` (s), predicted forward from the last sample; None before any."""
        if not self.sample_into(now, self._out):
            return None
        return Sample(*(float(x) for x in self._out))


class FilterpyInputFilter(InputFilter):
    """The same screened, gated filter with its Kalman predict and update done by filterpy's
    ``KalmanFilter`` (process noise from filterpy's ``Q_discrete_white_noise``): the node's default
    backend. The screening, step detection and forward prediction are the compiled backend's
    functions on the same state array, into which filterpy's x and P are mirrored after every
    operation, so both backends reject the same samples and agree to rounding (~1e-12)."""

    backend = "filterpy"

    def __init__(self, cfg: FilterConfig, *, hi: float | None = None) -> None:
        super().__init__(cfg, hi=hi)
        from filterpy.common import Q_discrete_white_noise
        from filterpy.kalman import KalmanFilter

        self._q_white = Q_discrete_white_noise
        self._dim = 2 if cfg.with_rate else 1
        self.kf = KalmanFilter(dim_x=self._dim, dim_z=1)
        self.kf.H = np.eye(1, self._dim)  # the level is measured, the rate is not
        self.kf.R = np.array([[cfg.meas_std ** 2]])
        self._z = np.zeros((1, 1))

    def _from_state(self) -> None:
        """A (re)start: the shared ``_start`` set the state array; filterpy takes it from there."""
        st, kf = self.state, self.kf
        kf.x = np.array([[st[_S_X0]], [st[_S_X1]]])[: self._dim]
        kf.P = np.array([[st[_S_P00], st[_S_P01]], [st[_S_P01], st[_S_P11]]])[: self._dim, : self._dim]

    def _to_state(self) -> None:
        st, x, p = self.state, self.kf.x, self.kf.P
        st[_S_X0], st[_S_P00] = x[0, 0], p[0, 0]
        if self._dim == 2:
            st[_S_X1], st[_S_P01], st[_S_P11] = x[1, 0], p[0, 1], p[1, 1]

    def _predict(self, dt: float) -> None:
        """x = F x, P = F P F' + Q: constant-velocity F with filterpy's white-noise Q, or a random walk."""
        q = self.cfg.process_std ** 2
        if self._dim == 2:
            self.kf.predict(F=np.array([[1.0, dt], [0.0, 1.0]]), Q=self._q_white(2, dt, q))
        else:
            self.kf.predict(F=np.eye(1), Q=np.array([[q * dt]]))
        self._to_state()

    def update(self, t: float, z: float, now: float | None = None) -> str | None:
        st, cfg, cnt = self.state, self.params, self.counts
        t, z = float(t), float(z)
        code = screen(st, cfg, cnt, t, z, math.nan if now is None else float(now))
        if code >= 0:
            return REJECT_REASONS[code]
        if restarts(st, cfg, t):
            _start(st, cfg, t, z)
            self._from_state()
            _accept(st, cnt, t)
            return None
        self._predict(t - st[_S_T_LAST])
        nu = (z - self.kf.x[0, 0]) / math.sqrt(self.kf.P[0, 0] + self.kf.R[0, 0])  # normalised innovation
        if note_innovation(st, cfg, t, z, nu):
            _start(st, cfg, t, _median_recent(st, cfg))  # a real step: restart at the run's level
            self._from_state()
            count_step(st, cnt, t)
            return None
        if abs(nu) > cfg[_C_GATE]:
            return REJECT_REASONS[count_outlier(cnt)]
        self._z[0, 0] = z
        self.kf.update(self._z)  # filterpy's update: K = P H' S^-1, Joseph-form P
        self._to_state()
        accept_corrected(st, cnt, t, z)
        return None


BACKENDS = {"compiled": InputFilter, "filterpy": FilterpyInputFilter}
assert set(BACKENDS) == set(ESTIMATOR_BACKENDS), "estimator.backend's choices (params.py) and the implementations"


def make_filter(cfg: FilterConfig, backend: str, *, hi: float | None = None) -> InputFilter:
    """An input filter on the named backend (``estimator.backend``: filterpy or compiled)."""
    try:
        cls = BACKENDS[backend]
    except KeyError:
        raise ValueError(f"unknown estimator backend {backend!r}: expected one of {', '.join(BACKENDS)}") from None
    return cls(cfg, hi=hi)


def feed_and_sample(filters: list[InputFilter], which: np.ndarray, stamp_s: np.ndarray, value: np.ndarray,
                    receive_s: np.ndarray, tick_s: np.ndarray, tick_end: np.ndarray, samples: np.ndarray,
                    have: np.ndarray, snap: np.ndarray) -> None:
    """``run_filters`` for any backend: the same loop through each filter's ``update`` and
    ``sample_into`` in Python (the filterpy backend's offline path)."""
    k = 0
    for c in range(tick_s.shape[0]):
        end = int(tick_end[c])
        while k < end:
            filters[int(which[k])].update(stamp_s[k], value[k], receive_s[k])
            k += 1
        for i, f in enumerate(filters):
            have[c, i] = f.sample_into(tick_s[c], samples[c, i])
            snap[c, i, :] = f.counts
