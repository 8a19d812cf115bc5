"""The growing-envelope hop detector (docs/model.md §10: "detecting a growing oscillation does not need a
fitted model"): the hop rule's "an envelope growing at a modal frequency over a few cycles".

Steps, for one channel of a window (vertical specific force or pitch rate) and a modal frequency f0 (the model's
least-damped mode, or one ``ssi.identify_modes`` found):

1. Band-pass around f0 and envelope. Default (``method="demodulate"``): complex demodulation, the analytic
   band-pass: x(t) e^{-j 2 pi f0 t} through a zero-phase Butterworth low-pass (``filter_order``, cut-off
   ``band_halfwidth`` f0), A(t) = 2 |.|: the Hilbert envelope of x band-passed to f0 (1 -+ ``band_halfwidth``),
   computed by a filter. ``method="hilbert"``: a Butterworth band-pass (``sosfiltfilt``) and
   A = |x + j H[x]| by ``scipy.signal.hilbert``; its FFT treats the window as periodic, so the newest cycles
   (where a hop shows) ring against the oldest: the demodulated envelope is the default for that reason.
2. ``edge_cycles`` at each end of the window are dropped (the zero-phase filter's end effects).
3. For each horizon of ``horizons_cycles`` cycles ending at the window's last usable sample: a least-squares line
   through ln A(t): the log-slope (growth rate, 1/s; an oscillation e^{sigma t} has slope sigma, docs/model.md
   eq. 4.2) and its coefficient of determination R^2.
4. **Decision** (the stated threshold): a horizon fires when its growth rate >= ``min_growth_rate_per_s``
   (0.02 1/s), its total growth slope x horizon >= its ``min_log_growth`` and R^2 >= its ``min_r2``:
   8 cycles: 2 neper, R^2 0.995; 16 cycles: 0.5 neper, 0.98; 32 cycles: 0.5 neper, 0.95. Growth that is both
   positive and *consistent*. A stable, lightly damped mode under road excitation has an envelope that wanders by
   several nepers (fades and surges over ~1 / (zeta omega) seconds) but rarely along a straight line in ln A for
   16-32 cycles; an unstable one grows at sigma until lift-off bounds it. Any horizon firing is a hop.
   The thresholds were set on 10 simulated hours of a stable zeta 0.02 truck on class C-E roads (0 detections
   there) and checked on 10 more (1 detection: a 16-cycle fit, R^2 0.992): bench/modal_id_bench.py.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.signal
from numpy.typing import ArrayLike

__all__ = ["EnvelopeOptions", "HorizonFit", "EnvelopeGrowth", "envelope_growth", "hop_detected"]


@dataclass(frozen=True, slots=True)
class EnvelopeOptions:
    """Settings of ``envelope_growth`` (module docstring)."""

    band_halfwidth: float = 0.2  # pass band f0 (1 -+ this)
    method: str = "demodulate"  # or "hilbert" (module docstring)
    filter_order: int = 2  # Butterworth order (band-pass: twice this many poles)
    edge_cycles: float = 1.0  # dropped at each end of the window
    horizons_cycles: tuple[float, ...] = (8.0, 16.0, 32.0)  # fitting horizons, in cycles of f0
    min_r2: tuple[float, ...] = (0.995, 0.98, 0.95)  # per horizon: how straight ln A must be
    min_log_growth: tuple[float, ...] = (2.0, 0.5, 0.5)  # per horizon: nepers over it (slope x horizon)
    min_growth_rate_per_s: float = 0.02  # the log-slope threshold, 1/s
    points_per_cycle: int = 20  # the fit's sampling of ln A


@dataclass(frozen=True, slots=True)
class HorizonFit:
    """The straight line through ln A over one horizon ending at the window's last usable sample."""

    cycles: float
    duration_s: float
    growth_rate_per_s: float  # the log-slope
    r2: float
    log_growth: float  # growth_rate x duration, nepers
    fires: bool


@dataclass(frozen=True, slots=True)
class EnvelopeGrowth:
    """The detector's verdict on one window and channel. ``reason`` non-empty: not evaluated (no hop)."""

    frequency_hz: float  # f0
    growth_rate_per_s: float  # the firing horizon's log-slope (the longest one that fired), else the longest fitted
    is_hop: bool
    fits: tuple[HorizonFit, ...]
    reason: str

    @property
    def ok(self) -> bool:
        return not self.reason


def _fit(t: np.ndarray, y: np.ndarray) -> tuple[float, float]:
    tm, ym = t.mean(), y.mean()
    dt, dy = t - tm, y - ym
    sxx = float(dt @ dt)
    syy = float(dy @ dy)
    slope = float(dt @ dy) / sxx
    r2 = 1.0 - float(np.sum((dy - slope * dt) ** 2)) / syy if syy > 0.0 else 0.0
    return slope, r2


def envelope_growth(signal: ArrayLike, rate_hz: float, frequency_hz: float,
                    options: EnvelopeOptions = EnvelopeOptions()) -> EnvelopeGrowth:
    """Is the envelope of ``signal`` (N,) around ``frequency_hz`` growing (module docstring)? Never raises on bad
    data: a window too short for the shortest horizon, non-finite or constant gives a reason and no hop."""
    o = options
    x = np.asarray(signal, dtype=np.float64).reshape(-1)
    f0 = float(frequency_hz)

    def fail(reason: str) -> EnvelopeGrowth:
        return EnvelopeGrowth(frequency_hz=f0, growth_rate_per_s=math.nan, is_hop=False, fits=(), reason=reason)

    if not len(o.min_r2) == len(o.min_log_growth) == len(o.horizons_cycles):
        return fail("options: one min_r2 and one min_log_growth per horizon")
    if not (math.isfinite(rate_hz) and rate_hz > 0.0):
        return fail(f"sample rate {rate_hz!r}: expected a positive number")
    hi = f0 * (1.0 + o.band_halfwidth)
    if not (math.isfinite(f0) and f0 > 0.0) or hi >= 0.5 * rate_hz:
        return fail(f"modal frequency {f0!r} Hz: expected positive, its band below Nyquist ({0.5 * rate_hz:g} Hz)")
    if not np.all(np.isfinite(x)):
        return fail(f"window has {int(np.count_nonzero(~np.isfinite(x)))} non-finite value(s) (NaN/inf)")
    usable = x.size / rate_hz - 2.0 * o.edge_cycles / f0
    shortest = min(o.horizons_cycles) / f0
    if usable < shortest:
        return fail(f"window too short: {x.size / rate_hz:.3g} s, the shortest horizon needs "
                    f"{shortest + 2.0 * o.edge_cycles / f0:.3g} s")
    x = x - x.mean()
    if not np.any(np.abs(x) > 1e-12 * max(1.0, float(np.max(np.abs(x))))):
        return fail("constant window: no oscillation")
    if o.method == "demodulate":
        sos = scipy.signal.butter(o.filter_order, o.band_halfwidth * f0, btype="lowpass", fs=rate_hz, output="sos")
        t = np.arange(x.size) / rate_hz
        env = 2.0 * np.abs(scipy.signal.sosfiltfilt(sos, x * np.exp(-2j * np.pi * f0 * t)))
    elif o.method == "hilbert":
        sos = scipy.signal.butter(o.filter_order, [f0 * (1.0 - o.band_halfwidth), hi], btype="bandpass",
                                  fs=rate_hz, output="sos")
        env = np.abs(scipy.signal.hilbert(scipy.signal.sosfiltfilt(sos, x)))
    else:
        return fail(f"options: method {o.method!r}: expected 'demodulate' or 'hilbert'")
    edge = int(math.ceil(o.edge_cycles / f0 * rate_hz))
    env = env[edge:env.size - edge]
    peak = float(np.max(env)) if env.size else 0.0
    if not peak > 0.0:
        return fail("no content in the modal band")
    step = max(1, int(rate_hz / (f0 * o.points_per_cycle)))
    log_env = np.log(np.maximum(env, 1e-12 * peak))
    fits = []
    for cycles, r2_min, growth_min in zip(o.horizons_cycles, o.min_r2, o.min_log_growth):
        n = int(round(cycles / f0 * rate_hz))
        if n > env.size or n < 3 * step:
            continue
        idx = np.arange(env.size - n, env.size, step)
        slope, r2 = _fit(idx / rate_hz, log_env[idx])
        duration = n / rate_hz
        fires = slope >= o.min_growth_rate_per_s and slope * duration >= growth_min and r2 >= r2_min
        fits.append(HorizonFit(cycles=float(cycles), duration_s=duration, growth_rate_per_s=slope, r2=r2,
                               log_growth=slope * duration, fires=fires))
    if not fits:
        return fail(f"window too short for a {min(o.horizons_cycles):g}-cycle horizon")
    fired = [f for f in fits if f.fires]
    chosen = fired[-1] if fired else fits[-1]
    return EnvelopeGrowth(frequency_hz=f0, growth_rate_per_s=chosen.growth_rate_per_s, is_hop=bool(fired),
                          fits=tuple(fits), reason="")


def hop_detected(min_observed_zeta: float, growths: list[EnvelopeGrowth] | tuple[EnvelopeGrowth, ...]) -> bool:
    """The hop rule's observation half: an observed damping ratio < 0 (``ModalEstimate.min_zeta``; NaN: none
    observed) or any envelope growing (``EnvelopeGrowth.is_hop``)."""
    return (math.isfinite(min_observed_zeta) and min_observed_zeta < 0.0) or any(g.is_hop for g in growths)
