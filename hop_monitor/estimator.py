"""Input estimation: one filterpy Kalman filter per input (no ROS imports).

Each ``InputFilter`` takes time-stamped raw measurements (seconds of message
time) and keeps an estimate of the level (and, for speed, its rate). Inputs are
screened before they reach the filter: non-finite, out of range, out of order
or duplicated samples are rejected and counted; samples whose innovation is
beyond ``gate_sigma`` are gated out as outliers, unless a run of them all on
one side says the signal really stepped (payload loading/dumping), in which
case the filter re-starts at the new level.
"""

from __future__ import annotations

import math
from collections import Counter, deque
from dataclasses import dataclass

import numpy as np
from filterpy.kalman import KalmanFilter

__all__ = ["FilterConfig", "InputFilter", "Sample", "SPEED", "GRADE", "PAYLOAD", "REJECT_REASONS"]

REJECT_REASONS = ("non_finite", "out_of_range", "out_of_order", "duplicate", "outlier", "future_stamp")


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


class InputFilter:
    """Screened, gated Kalman filter for one scalar input."""

    def __init__(self, cfg: FilterConfig, *, hi: float | None = None) -> None:
        self.cfg = cfg
        self.hi = cfg.hi if hi is None else hi
        self.rejected: Counter[str] = Counter({r: 0 for r in REJECT_REASONS})
        self.accepted = 0
        self.steps = 0
        self.reset()

    # ------------------------------------------------------------ state
    def reset(self) -> None:
        """Forget everything but the counters (a backward clock jump, a long gap)."""
        dim = 2 if self.cfg.with_rate else 1
        self.kf = KalmanFilter(dim_x=dim, dim_z=1)
        self.kf.H = np.eye(1, dim)
        self.kf.R = np.array([[self.cfg.meas_std**2]])
        self.t_last: float | None = None  # time the state is predicted to
        self.t_accept: float | None = None  # time of the last accepted sample (for age)
        self.z_last: float | None = None
        self._recent: deque[tuple[float, float]] = deque(maxlen=self.cfg.step_count)  # (z, normalised innovation)

    @property
    def initialised(self) -> bool:
        return self.t_last is not None

    def _start(self, t: float, z: float) -> None:
        self.kf.x = np.zeros((self.kf.dim_x, 1))
        self.kf.x[0, 0] = z
        P = np.zeros((self.kf.dim_x, self.kf.dim_x))
        P[0, 0] = self.cfg.meas_std**2
        if self.cfg.with_rate:
            P[1, 1] = (5.0 * self.cfg.process_std) ** 2  # rate unknown at start
        self.kf.P = P
        self.t_last, self.t_accept, self.z_last = t, t, z
        self._recent.clear()

    def _transition(self, dt: float) -> tuple[np.ndarray, np.ndarray]:
        q = self.cfg.process_std**2
        if self.cfg.with_rate:
            F = np.array([[1.0, dt], [0.0, 1.0]])
            # filterpy's Q_discrete_white_noise(dim=2, dt, q), in closed form (it is 30x faster)
            Q = q * np.array([[0.25 * dt**4, 0.5 * dt**3], [0.5 * dt**3, dt**2]])
        else:
            F = np.eye(1)
            Q = np.array([[q * dt]])
        return F, Q

    # ------------------------------------------------------------ input
    def update(self, t: float, z: float) -> str | None:
        """Feed one raw sample at message time ``t`` (s). Returns the reject reason or None."""
        if not (math.isfinite(z) and math.isfinite(t)):
            return self._reject("non_finite")
        if not self.cfg.lo <= z <= self.hi:
            return self._reject("out_of_range")
        if self.t_last is not None:
            if t < self.t_last:
                return self._reject("out_of_order")
            if t == self.t_last and z == self.z_last:
                return self._reject("duplicate")
        if self.t_last is None or t - self.t_last > self.cfg.max_gap_s:
            self._start(t, z)
            self.accepted += 1
            return None
        F, Q = self._transition(t - self.t_last)
        self.kf.predict(F=F, Q=Q)
        S = float(self.kf.P[0, 0] + self.kf.R[0, 0])
        nu = (z - float(self.kf.x[0, 0])) / math.sqrt(S)  # normalised innovation
        self._recent.append((z, nu))
        self.t_last = t
        if self._stepped():
            # a real step (loading, dumping): restart at the level of the run
            self._start(t, float(np.median([r[0] for r in self._recent])))
            self.steps += 1
            self.accepted += 1
            return None
        if abs(nu) > self.cfg.gate_sigma:
            return self._reject("outlier")
        self.kf.update(np.array([[z]]))
        self.z_last, self.t_accept = z, t
        self.accepted += 1
        return None

    def _stepped(self) -> bool:
        if len(self._recent) < self.cfg.step_count:
            return False
        nus = [r[1] for r in self._recent]
        s = self.cfg.step_sigma
        return all(n > s for n in nus) or all(n < -s for n in nus)

    def _reject(self, reason: str) -> str:
        self.rejected[reason] += 1
        return reason

    # ------------------------------------------------------------ output
    def sample(self, now: float) -> Sample | None:
        """Estimate at ``now`` (s), predicted forward from the last sample; None before any."""
        if self.t_last is None:
            return None
        dt = max(0.0, now - self.t_last)
        x = self.kf.x[:, 0]
        rate = float(x[1]) if self.cfg.with_rate else 0.0
        level = float(x[0]) + rate * dt
        F, Q = self._transition(dt)
        P = F @ self.kf.P @ F.T + Q
        return Sample(value=level, rate=rate, std=math.sqrt(max(float(P[0, 0]), 0.0)),
                      age_s=now - (self.t_accept if self.t_accept is not None else self.t_last))
