"""The fit (docs/model.md §12): the truck parameters whose model modes best match the observed ones.

Unknowns are the logarithms x_i = ln(p_i / p_i,start) of the ``parameters.fit_parameters``. Residuals, each
divided by its 1-sigma (``scipy.optimize.least_squares``, trust region, soft-L1 loss, bounded to a factor of 10):

- per observation, (f_obs - f_pred) / sigma_f and, where the identifier reads it one to one
  (``ZETA_READ_LIMIT``), (zeta_obs - zeta_pred) / sigma_zeta; the prediction is the model's mode of the observed
  label (nearest in frequency; of any label if the model has none of that label), averaged over the window's
  operating points (``predict``);
- per parameter, a weak prior x_i / ln(PRIOR_FACTOR): the starting value is believed to within a factor of
  ``PRIOR_FACTOR`` (1 sigma). It keeps the problem well posed where the data say nothing and moves nothing the
  data do pin.

**Uncertainty**: the covariance P = (J^T J)^-1 at the solution (J of all residuals), scaled by the reduced chi^2
when it exceeds 1, the interval exp(x +- 1.96 sqrt(P_ii)); widened on either side to the 2.5/97.5 % points of
``BOOTSTRAP_RESAMPLES`` refits on the windows resampled with replacement (the model is not linear in the
parameters over such intervals), and clipped to the bounds. A parameter is **pinned** when that 95 % interval
lies within [value / 1.3, 1.3 value] (``PINNED_HALF_WIDTH``, in log space); otherwise the report says why not: no window of the truck state it
belongs to (I_yy,full needs loaded windows), only a combination with another parameter is pinned (their
correlation), or the data barely see it. (Holding the unpinned ones at their starting values and refitting the
rest was tried and rejected: a held parameter that correlates with a pinned one biases it.)

**Written values**: the file changes only what the data pin: a pinned parameter at its best fit, every other at
its starting value -- a value the data cannot fix is not written as if they had (the best fit moves an unpinned
stiffness or inertia wherever the prior lets it, ×0.3 or ×2.3 on one haul cycle, and with it the margin: the
model's least damping ratio zeta_min over the windows rose from 0.057 to 0.093 that way). The report gives zeta_min
over the windows and chi^2 for the starting, best-fit and written trucks (``least_damping``), so how much of the
fit the written truck keeps is visible. (Also tried and rejected: holding the unpinned at their starting values
and refitting the rest -- a held parameter that correlates with a pinned one biases it, 14-19 % on noise-free
empty-truck data; and the pessimistic truck of the whole covariance -- the best fit moved 1.645 sigma toward a
lower zeta_min -- an implausible truck, k_tf halved and I_yy,empty doubled, that warns wherever it is empty.)
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Mapping

import numpy as np
import scipy.optimize
from numpy.typing import NDArray

from ..errors import ConfigError
from ..model.stability import ModelOptions, finish, pitch_dominated, prepare
from ..model.truck import TruckDescription
from ..observe import PITCH
from .observations import LOADED_FRACTION, ModeObservation, ObservationSet, WindowOperatingPoints
from .parameters import IYY_EMPTY, IYY_FULL, FitParameter, fit_parameters

__all__ = ["FittedParameter", "ObservationFit", "CalibrationResult", "predict", "calibrate", "gate", "truck_with", "least_damping", "GATE_FRACTION",
           "PRIOR_FACTOR", "PINNED_HALF_WIDTH", "ZETA_READ_LIMIT", "BOOTSTRAP_RESAMPLES", "BOUND_FACTOR", "Z95"]

PRIOR_FACTOR = 2.0  # the starting value is believed to within this factor (1 sigma, log-normal)
PINNED_HALF_WIDTH = 0.30  # pinned: the 95 % interval lies within +-30 % of the value (log sigma < ln 1.3 / 1.96)
BOUND_FACTOR = 10.0  # the fit stays within this factor of the starting value
Z95 = 1.959964  # two-sided 95 % of a normal distribution
LOSS, LOSS_SCALE = "soft_l1", 2.0  # robust: a residual beyond ~2 sigma counts less and less (a mislabelled or
# spurious mode of one window must not drag the truck to fit it)
MAX_EVALUATIONS = 200

BOOTSTRAP_RESAMPLES = 30  # refits on the windows resampled with replacement (0: the covariance alone)
BOOTSTRAP_SEED = 0
BOOTSTRAP_EVALUATIONS = 60
# an observed damping ratio is fitted only where the identifier reads it one to one: on 60 s windows of a drive,
# SSI-COV reads the bounce mode at zeta 0.024 / 0.046 as 0.022 / 0.043, but compresses a more damped one (0.068 reads
# 0.055, the empty true truck's 0.107 reads 0.076; PyOMA2 alike; bench/calibration_bench.py section 0); both the
# observed value and the starting truck's prediction must be at most this
ZETA_READ_LIMIT = 0.06
GATE_FRACTION = 0.35  # an observed mode further than this (relative) from every model mode of the starting truck at
# its window is not one of the model's modes (a road-input peak, a mislabelled pole): left out, and counted


@dataclass(frozen=True, slots=True)
class FittedParameter:
    parameter: FitParameter
    start: float  # SI, as the starting file gives it
    value: float  # SI, calibrated
    low95: float  # SI, the 95 % interval
    high95: float
    posterior_ratio: float  # posterior sigma / prior sigma (0: pinned exactly, 1: the data say nothing)
    pinned: bool
    note: str  # why it is not pinned ("" when pinned)
    written: float = math.nan  # SI, the file's value (module docstring, "Written values")

    @property
    def change_fraction(self) -> float:
        return self.value / self.start - 1.0


@dataclass(frozen=True, slots=True)
class ObservationFit:
    """One observation beside the model's prediction with the starting and the calibrated parameters."""

    observation: ModeObservation
    frequency_before_hz: float
    zeta_before: float
    frequency_after_hz: float
    zeta_after: float


@dataclass(frozen=True, slots=True)
class CalibrationResult:
    parameters: tuple[FittedParameter, ...]
    fits: tuple[ObservationFit, ...]
    truck: TruckDescription  # the calibrated truck as written
    params: Mapping[str, Any]  # every validated parameter, the fitted ones as written
    data: ObservationSet  # what was fitted (after the gate)
    chi2_before: float  # sum of squared weighted data residuals (no prior terms)
    chi2_after: float
    n_residuals: int  # data residuals: a frequency per observation, and its damping ratio where readable
    converged: bool
    message: str
    zeta_fitted: int = 0  # observations whose damping ratio was fitted (the others: frequency only)
    best_truck: TruckDescription | None = None  # the best fit
    zeta_min_start: float = math.nan  # the least damping ratio, mean over the windows: the starting truck's,
    zeta_min_best: float = math.nan  # the best fit's,
    zeta_min_written: float = math.nan  # and the written truck's
    chi2_written: float = math.nan  # the data residuals' chi^2 with the written truck
    resamples: int = 0  # bootstrap refits behind the intervals

    def parameter(self, name: str) -> FittedParameter:
        return next(p for p in self.parameters if p.parameter.name == name)


def truck_with(params: Mapping[str, Any], values: Mapping[str, float]) -> TruckDescription:
    """The truck of ``params`` with ``values`` (params-file names) in place of its own."""
    return TruckDescription.from_params({**params, **values}, source="calibration")


def _window_modes(truck: TruckDescription, options: ModelOptions, points) -> tuple[NDArray, NDArray, NDArray]:
    """Eigenvalues of the window's operating points: (s (n, 5) complex, label pitch (n, 5) bool, oscillatory
    (n, 5) bool) (docs/model.md eq. 3.7; labels as the monitor's, §7.10)."""
    vp = truck.at_operating_point(points.payload_kg, points.grade_rad, points.accel_mps2)
    with np.errstate(all="ignore"):
        batch = prepare(vp, points.speed_mps, points.grade_rad, points.accel_mps2, options)
    A = np.where(np.isfinite(batch.A), batch.A, 0.0)
    s, v = np.linalg.eig(A)
    pitch = pitch_dominated(v, 0.5 * truck.wheelbase_m)
    oscillatory = (s.imag > 1e-12 * np.abs(s)) & batch.feasible[:, None]
    return s, pitch, oscillatory


def _predicted(s, pitch, oscillatory, label: str, frequency_hz: float) -> tuple[float, float]:
    """The window mean of the model's mode matching an observation (label, then nearest in frequency)."""
    f = s.imag / (2 * math.pi)
    zeta = -s.real / np.abs(s)
    want = oscillatory & (pitch if label == PITCH else ~pitch)
    use = np.where(want.any(axis=1)[:, None], want, oscillatory)
    dist = np.where(use, np.abs(f - frequency_hz), np.inf)
    k = np.argmin(dist, axis=1)
    rows = np.flatnonzero(np.isfinite(dist[np.arange(len(k)), k]))
    if rows.size == 0:
        return math.nan, math.nan
    return float(f[rows, k[rows]].mean()), float(zeta[rows, k[rows]].mean())


def _windows(data: ObservationSet) -> tuple[WindowOperatingPoints, dict[int, slice]]:
    """Every distinct window's operating points joined in one batch, and each window's slice of it."""
    parts: list[WindowOperatingPoints] = []
    where: dict[int, slice] = {}
    stop = 0
    for o in data.observations:
        if id(o.points) not in where:
            where[id(o.points)] = slice(stop, stop + len(o.points))
            stop += len(o.points)
            parts.append(o.points)
    joined = WindowOperatingPoints(*(np.concatenate([getattr(p, f) for p in parts])
                                     for f in ("speed_mps", "grade_rad", "payload_kg", "accel_mps2")))
    return joined, where


def predict(truck: TruckDescription, options: ModelOptions, data: ObservationSet) -> tuple[NDArray, NDArray]:
    """The model's (frequency Hz, zeta) for each observation of ``data`` (module docstring): every window's
    operating points in one batch."""
    joined, where = _windows(data)
    s, pitch, oscillatory = _window_modes(truck, options, joined)
    f_out, z_out = np.empty(len(data)), np.empty(len(data))
    for i, o in enumerate(data.observations):
        sl = where[id(o.points)]
        f_out[i], z_out[i] = _predicted(s[sl], pitch[sl], oscillatory[sl], o.label, o.frequency_hz)
    return f_out, z_out


def least_damping(truck: TruckDescription, options: ModelOptions, data: ObservationSet) -> float:
    """The model's least damping ratio zeta_min (docs/model.md §4), averaged over every window's operating points
    (the report's figure for the starting, best-fit and written trucks)."""
    pts, _ = _windows(data)
    vp = truck.at_operating_point(pts.payload_kg, pts.grade_rad, pts.accel_mps2)
    with np.errstate(all="ignore"):
        zeta = finish(prepare(vp, pts.speed_mps, pts.grade_rad, pts.accel_mps2, options)).zeta_min
    return float(np.nanmean(zeta))


def _not_pinned_note(p: FitParameter, i: int, corr: NDArray, names: list[str], ratio: float,
                     loaded: NDArray) -> str:
    if p.name == IYY_FULL and not loaded.any():
        return "no loaded-truck window (payload > 50 % of capacity): the data cannot fix the loaded I_yy"
    if p.name == IYY_EMPTY and loaded.all():
        return "no empty-truck window (payload < 50 % of capacity): the data cannot fix the empty I_yy"
    others = [(abs(corr[i, j]), j) for j in range(len(names)) if j != i]
    if others:
        c, j = max(others)
        if c >= 0.7:
            return (f"only a combination with {names[j]} is pinned (correlation {corr[i, j]:+.2f}); "
                    f"the data see it {'weakly' if ratio < 0.9 else 'hardly'} on its own")
    return "the observed modes barely depend on it" if ratio >= 0.9 else "seen weakly, more data would pin it"


def gate(params: Mapping[str, Any], data: ObservationSet) -> tuple[ObservationSet, int]:
    """``data`` without the observations no mode of the starting truck comes within GATE_FRACTION of (module
    docstring), and how many were left out."""
    options = ModelOptions.from_params(params, power_limit_infeasible=False)
    f, _ = predict(TruckDescription.from_params(params), options, data)
    keep = [o for o, fp in zip(data.observations, f) if math.isfinite(fp) and
            abs(o.frequency_hz - fp) <= GATE_FRACTION * fp]
    dropped = len(data) - len(keep)
    skipped = dict(data.skipped)
    if dropped:
        skipped["mode: no model mode within 35 % of its frequency"] = dropped
    return ObservationSet(tuple(keep), data.recordings, data.window_s, skipped), dropped


def calibrate(params: Mapping[str, Any], data: ObservationSet, *, resamples: int | None = None) -> CalibrationResult:
    """Fit ``fit_parameters(params)`` to ``data`` (module docstring), starting from validated ``params``:
    observations far from every model mode are left out (``gate``); the damping ratios the identifier cannot read
    one to one are not fitted (``ZETA_READ_LIMIT``); ``resamples`` bootstrap refits widen the intervals."""
    data, _ = gate(params, data)
    if not len(data):
        raise ConfigError("no observed mode is near a mode of the starting truck (within 35 %): "
                          "is it the right truck file?")
    return _fit(params, data, BOOTSTRAP_RESAMPLES if resamples is None else int(resamples))


def _fit(params: Mapping[str, Any], data: ObservationSet, resamples: int) -> CalibrationResult:
    """The weighted least-squares fit of ``data`` from the starting values, and its intervals (module docstring)."""
    plist = fit_parameters(params)
    names = [p.name for p in plist]
    start = np.array([float(params[n]) for n in names])
    options = ModelOptions.from_params(params, power_limit_infeasible=False)
    f_obs = np.array([o.frequency_hz for o in data.observations])
    z_obs = np.array([o.zeta for o in data.observations])
    sf = np.array([o.frequency_std_hz for o in data.observations])
    sz = np.array([o.zeta_std for o in data.observations])
    start_truck = TruckDescription.from_params(params)
    _, z_start = predict(start_truck, options, data)
    use_zeta = (z_obs <= ZETA_READ_LIMIT) & (z_start <= ZETA_READ_LIMIT)  # read one to one: fitted
    prior_sigma = math.log(PRIOR_FACTOR)

    def data_residuals(x: NDArray) -> NDArray:
        truck = truck_with(params, dict(zip(names, (start * np.exp(x)).tolist())))
        f, z = predict(truck, options, data)
        r = np.concatenate([(f_obs - f) / sf, np.where(use_zeta, (z_obs - z) / sz, 0.0)])
        return np.where(np.isfinite(r), r, 1e3)  # a mode the model no longer has: a large, finite miss

    def residuals(x: NDArray) -> NDArray:
        return np.concatenate([data_residuals(x), x / prior_sigma])

    bound = math.log(BOUND_FACTOR)
    symbols = [q.symbol for q in plist]
    loaded = data.payload_fractions(start_truck) > LOADED_FRACTION

    def solve(fun, x0: NDArray, max_nfev: int):
        return scipy.optimize.least_squares(fun, x0, bounds=(-bound, bound), method="trf", x_scale=1.0, loss=LOSS,
                                            f_scale=LOSS_SCALE, diff_step=1e-4, xtol=1e-8, ftol=1e-8,
                                            max_nfev=max_nfev)

    sol = solve(residuals, np.zeros(len(names)), MAX_EVALUATIONS)
    x = sol.x
    # the covariance, scaled up by the reduced chi^2 where the residuals scatter more than their sigmas say
    n_used = int(np.count_nonzero(np.concatenate([np.ones(len(data), dtype=bool), use_zeta])))
    reduced = float(np.sum(data_residuals(x) ** 2)) / max(n_used - len(names), 1)
    P = np.linalg.pinv(sol.jac.T @ sol.jac) * max(1.0, reduced)
    sigma = np.sqrt(np.clip(np.diag(P), 0.0, None))
    unit = np.where(sigma > 0, sigma, 1.0)
    corr = P / np.outer(unit, unit)
    low, high = x - Z95 * sigma, x + Z95 * sigma
    # a bootstrap over the windows (each window's modes together): the fit's spread where the model is not
    # linear in the parameters over their intervals; the interval is the wider of the two on each side
    windows = sorted({(o.recording, o.start_s) for o in data.observations})
    if len(windows) >= 3 and resamples > 0:
        index = {w: [i for i, o in enumerate(data.observations) if (o.recording, o.start_s) == w] for w in windows}
        rng = np.random.default_rng(BOOTSTRAP_SEED)
        xs = []
        for _ in range(resamples):
            pick = [index[windows[k]] for k in rng.integers(0, len(windows), len(windows))]
            counts = np.bincount(np.concatenate(pick), minlength=len(data)).astype(np.float64)
            weights = np.sqrt(np.concatenate([counts, counts]))

            def resampled(xb: NDArray, weights=weights) -> NDArray:
                return np.concatenate([weights * data_residuals(xb), xb / prior_sigma])
            xs.append(solve(resampled, x, BOOTSTRAP_EVALUATIONS).x)
        xs = np.array(xs)
        low = np.minimum(low, np.percentile(xs, 2.5, axis=0))
        high = np.maximum(high, np.percentile(xs, 97.5, axis=0))
    low, high = np.maximum(low, -bound), np.minimum(high, bound)  # the fit never leaves its bounds
    half = math.log(1.0 + PINNED_HALF_WIDTH)
    pinned = (high - x < half) & (x - low < half)
    values = start * np.exp(x)
    # the file's values (module docstring, "Written values"): what the data pin, the rest as it started
    at = lambda xx: truck_with(params, dict(zip(names, (start * np.exp(xx)).tolist())))  # noqa: E731
    written = np.where(pinned, values, start)
    fitted = []
    for i, p in enumerate(plist):
        ratio = float(sigma[i] / prior_sigma)
        note = "" if pinned[i] else _not_pinned_note(p, i, corr, symbols, ratio, loaded)
        fitted.append(FittedParameter(p, float(start[i]), float(values[i]), float(start[i] * math.exp(low[i])),
                                      float(start[i] * math.exp(high[i])), ratio, bool(pinned[i]), note,
                                      float(written[i])))
    calibrated = {**params, **dict(zip(names, written.tolist()))}
    truck = TruckDescription.from_params(calibrated, source="calibration")
    best = at(x)
    before, after = predict(start_truck, options, data), predict(best, options, data)
    fits = tuple(ObservationFit(o, float(before[0][i]), float(before[1][i]), float(after[0][i]), float(after[1][i]))
                 for i, o in enumerate(data.observations))
    chi2 = lambda x: float(np.sum(data_residuals(x) ** 2))  # noqa: E731
    return CalibrationResult(tuple(fitted), fits, truck, calibrated, data, chi2(np.zeros(len(names))), chi2(x),
                             n_used, bool(sol.success), str(sol.message), int(np.count_nonzero(use_zeta)), best,
                             least_damping(start_truck, options, data),
                             least_damping(best, options, data), least_damping(truck, options, data),
                             chi2(np.log(written / start)), resamples)
