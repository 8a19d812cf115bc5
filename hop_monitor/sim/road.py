"""Road roughness: ISO 8608 displacement profiles and the road input the two axles see.

ISO 8608 (docs/model.md §9 "Road"): the one-sided displacement PSD of a road class is
G_d(n) = G_d(n0) (n / n0)^-2, n0 = 0.1 cycle/m, n in cycles/m. A profile is synthesised as a sum of
sinusoids, one per spatial-frequency bin n_k of a uniform grid in the band, with amplitude
sqrt(2 G_d(n_k) dn) and a phase drawn from a seeded ``numpy.random.Generator``: each sinusoid carries
power G_d(n_k) dn, so the profile's PSD is G_d over the band. With ``amplitudes="rayleigh"`` each amplitude is
also multiplied by a Rayleigh variate r with E r^2 = 1 (drawn after the phases, from the same generator): the same
expected PSD, but a Gaussian road, whose power per bin scatters as chi^2 with 2 degrees of freedom, where the
fixed-amplitude sum's is exact (it varies less from seed to seed). The sum is evaluated exactly on a
uniform grid with one inverse real FFT; a shift of the profile (the rear axle, L = a + b behind the
front) is a phase factor per bin, so the rear input is exactly the front's delayed by L / V.
Elevation u is up positive (docs/model.md §9); ``rate`` columns are du/dt along the truck's path.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.fft
from numpy.typing import NDArray

from ..errors import ConfigError

__all__ = ["ROAD_CLASSES", "REFERENCE_SPATIAL_FREQUENCY_CPM", "DEFAULT_BAND_CPM", "AMPLITUDES", "RoadSpectrum",
           "RoadProfile", "RoadInput", "time_grid", "displacement_psd_m3", "road_spectrum", "iso8608_profile",
           "iso8608_road", "zero_road", "step_road"]

# Geometric-mean G_d(n0) per class, m^3 (docs/model.md §9: 16e-6 for A, x4 per class).
ROAD_CLASSES: dict[str, float] = {c: 16e-6 * 4.0**i for i, c in enumerate("ABCDEFGH")}
REFERENCE_SPATIAL_FREQUENCY_CPM = 0.1  # n0, cycles/m
DEFAULT_BAND_CPM = (0.01, 10.0)  # synthesis band, cycles/m (docs/model.md §9)
AMPLITUDES = ("fixed", "rayleigh")  # the sinusoids' amplitudes: sqrt(2 G_d dn) exactly, or times a Rayleigh variate


def _class_level(road_class: str) -> float:
    key = str(road_class).strip().upper()
    if key not in ROAD_CLASSES:
        raise ConfigError(f"road class {road_class!r} is not an ISO 8608 class: expected one of "
                          f"{', '.join(ROAD_CLASSES)}")
    return ROAD_CLASSES[key]


def displacement_psd_m3(spatial_frequency_cpm: NDArray[np.float64] | float, road_class: str) -> NDArray[np.float64]:
    """ISO 8608 one-sided displacement PSD G_d(n) = G_d(n0) (n / n0)^-2, m^3 (= m^2 per cycle/m)."""
    n = np.asarray(spatial_frequency_cpm, dtype=np.float64)
    return _class_level(road_class) * (n / REFERENCE_SPATIAL_FREQUENCY_CPM) ** -2.0


@dataclass(frozen=True, slots=True)
class RoadSpectrum:
    """A synthesised profile as its sinusoids: u(s) = sum_k amplitude_m[k] cos(2 pi n_k s + phase_rad[k]).

    The bins are ``bin_index * spacing_cpm`` (a uniform grid, the FFT's), so the sum is periodic in
    ``period_m = 1 / spacing_cpm``, longer than any stretch it is evaluated on."""

    road_class: str
    spacing_cpm: float  # dn, cycles/m
    bin_index: NDArray[np.int64]  # k: n_k = k dn
    amplitude_m: NDArray[np.float64]  # sqrt(2 G_d(n_k) dn) (times a Rayleigh variate for a Gaussian road)
    phase_rad: NDArray[np.float64]

    @property
    def spatial_frequency_cpm(self) -> NDArray[np.float64]:
        return self.bin_index * self.spacing_cpm

    @property
    def period_m(self) -> float:
        return 1.0 / self.spacing_cpm

    def on_grid(self, n_points: int, step_m: float, shift_m: float = 0.0,
                derivative: bool = False) -> NDArray[np.float64]:
        """u(j step - shift) for j = 0..n_points-1 (or du/ds with ``derivative``), exactly, by one inverse FFT.
        The grid must be the one the spectrum was built for: step_m * n_fft = period_m."""
        n_fft = int(round(self.period_m / step_m))
        coef = np.zeros(n_fft // 2 + 1, dtype=np.complex128)
        n = self.spatial_frequency_cpm
        # irfft: x_j = (1/N) (X_0 + 2 Re sum_k X_k e^{2 pi i k j / N}); X_k = (N/2) A_k e^{i phi_k} gives the sum.
        c = 0.5 * n_fft * self.amplitude_m * np.exp(1j * (self.phase_rad - 2.0 * np.pi * n * shift_m))
        if derivative:
            c = c * (2j * np.pi * n)
        coef[self.bin_index] = c
        return scipy.fft.irfft(coef, n_fft)[:n_points]


def road_spectrum(road_class: str, length_m: float, step_m: float, rng: np.random.Generator | int | None,
                  band_cpm: tuple[float, float] = DEFAULT_BAND_CPM, *,
                  amplitudes: str = "fixed") -> tuple[RoadSpectrum, int]:
    """The sinusoids of a class's profile on a grid of ``step_m`` covering at least ``length_m``, and the grid's
    FFT length. Bins: the grid's frequencies inside ``band_cpm`` and below its Nyquist frequency 1/(2 step)
    (content above it cannot be sampled; the upper band edge is then the Nyquist frequency). ``amplitudes``:
    "fixed" (the default) or "rayleigh" (a Gaussian road: module docstring); the phases are the same either way."""
    level = _class_level(road_class)
    if amplitudes not in AMPLITUDES:
        raise ConfigError(f"road amplitudes {amplitudes!r}: expected one of {', '.join(AMPLITUDES)}")
    lo, hi = band_cpm
    if not (math.isfinite(lo) and math.isfinite(hi) and 0.0 < lo < hi):
        raise ConfigError(f"road band {band_cpm} cycles/m: expected 0 < low < high")
    if not (step_m > 0.0 and math.isfinite(step_m) and length_m > 0.0 and math.isfinite(length_m)):
        raise ConfigError(f"road grid: step {step_m:g} m and length {length_m:g} m must be positive and finite")
    n_fft = scipy.fft.next_fast_len(int(math.ceil(length_m / step_m)) + 1, real=True)
    dn = 1.0 / (n_fft * step_m)
    k = np.arange(1, (n_fft - 1) // 2 + 1)  # strictly below the Nyquist bin
    n = k * dn
    keep = (n >= lo) & (n <= hi)
    k = k[keep]
    gen = rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)
    phase = gen.uniform(0.0, 2.0 * np.pi, size=k.size)
    amplitude = np.sqrt(2.0 * level * (k * dn / REFERENCE_SPATIAL_FREQUENCY_CPM) ** -2.0 * dn)
    if amplitudes == "rayleigh":  # r = sqrt(-ln(1 - U)), U uniform on [0, 1): Rayleigh with E r^2 = 1
        amplitude = amplitude * np.sqrt(-np.log1p(-gen.uniform(size=k.size)))
    return RoadSpectrum(road_class=str(road_class).strip().upper(), spacing_cpm=dn, bin_index=k,
                        amplitude_m=amplitude, phase_rad=phase), n_fft


@dataclass(frozen=True, slots=True)
class RoadProfile:
    """A road's elevation along its length (up positive)."""

    s_m: NDArray[np.float64]
    elevation_m: NDArray[np.float64]
    spectrum: RoadSpectrum


def iso8608_profile(road_class: str, length_m: float, step_m: float, seed: np.random.Generator | int | None = 0,
                    band_cpm: tuple[float, float] = DEFAULT_BAND_CPM, *, amplitudes: str = "fixed") -> RoadProfile:
    """An ISO 8608 profile of ``road_class`` sampled every ``step_m`` over ``length_m`` (seeded, reproducible;
    ``amplitudes``: ``road_spectrum``'s)."""
    spectrum, _ = road_spectrum(road_class, length_m, step_m, seed, band_cpm, amplitudes=amplitudes)
    n_points = int(math.floor(length_m / step_m + 1e-9)) + 1
    return RoadProfile(s_m=np.arange(n_points) * step_m, elevation_m=spectrum.on_grid(n_points, step_m),
                       spectrum=spectrum)


@dataclass(frozen=True, slots=True)
class RoadInput:
    """Road elevation under each axle over time (up positive) and its rate; the rear sees the front delayed by
    ``rear_delay_s`` = L / V."""

    t_s: NDArray[np.float64]
    front_m: NDArray[np.float64]
    rear_m: NDArray[np.float64]
    front_rate_mps: NDArray[np.float64]
    rear_rate_mps: NDArray[np.float64]
    rear_delay_s: float
    description: str

    @property
    def is_zero(self) -> bool:
        return not (np.any(self.front_m) or np.any(self.rear_m) or np.any(self.front_rate_mps)
                    or np.any(self.rear_rate_mps))

    def stacked(self) -> NDArray[np.float64]:
        """(N, 4): u_f, u_r, du_f/dt, du_r/dt: the input vector of ``response.TruckModel``."""
        return np.column_stack([self.front_m, self.rear_m, self.front_rate_mps, self.rear_rate_mps])


def time_grid(duration_s: float, rate_hz: float) -> NDArray[np.float64]:
    """0, 1/rate, ..., duration (inclusive where it falls on the grid)."""
    if not (duration_s > 0.0 and math.isfinite(duration_s)):
        raise ConfigError(f"duration {duration_s:g} s: must be positive and finite")
    if not (rate_hz > 0.0 and math.isfinite(rate_hz)):
        raise ConfigError(f"rate {rate_hz:g} Hz: must be positive and finite")
    return np.arange(int(math.floor(duration_s * rate_hz + 1e-9)) + 1) / rate_hz


def iso8608_road(road_class: str, speed_mps: float, wheelbase_m: float, duration_s: float, rate_hz: float,
                 seed: np.random.Generator | int | None = 0,
                 band_cpm: tuple[float, float] = DEFAULT_BAND_CPM, *, amplitudes: str = "fixed") -> RoadInput:
    """What the axles of a truck at ``speed_mps`` see on an ISO 8608 road: the front at s = V t, the rear at
    s = V t - L (so exactly the front's input delayed by L / V); temporal frequency f = n V. ``amplitudes``:
    "fixed" or "rayleigh" (a Gaussian road: ``road_spectrum``)."""
    if not (speed_mps > 0.0 and math.isfinite(speed_mps)):
        raise ConfigError(f"speed {speed_mps:g} m/s: a road input needs a positive speed (the rear axle sees the "
                          "front's road L / V later)")
    if not (wheelbase_m > 0.0 and math.isfinite(wheelbase_m)):
        raise ConfigError(f"wheelbase {wheelbase_m:g} m: must be positive")
    t = time_grid(duration_s, rate_hz)
    step = speed_mps / rate_hz
    # the grid covers the rear's stretch too (from s = -L), so the periodic sum never repeats within the run
    spectrum, _ = road_spectrum(road_class, speed_mps * t[-1] + wheelbase_m + step, step, seed, band_cpm,
                                amplitudes=amplitudes)
    n = t.size
    front = spectrum.on_grid(n, step)
    rear = spectrum.on_grid(n, step, shift_m=wheelbase_m)
    front_rate = speed_mps * spectrum.on_grid(n, step, derivative=True)  # du/dt = V du/ds
    rear_rate = speed_mps * spectrum.on_grid(n, step, shift_m=wheelbase_m, derivative=True)
    return RoadInput(t_s=t, front_m=front, rear_m=rear, front_rate_mps=front_rate, rear_rate_mps=rear_rate,
                     rear_delay_s=wheelbase_m / speed_mps,
                     description=("Gaussian " if amplitudes == "rayleigh" else "")
                                 + f"ISO 8608 class {spectrum.road_class}, {band_cpm[0]:g}-"
                                 f"{min(band_cpm[1], 0.5 / step):g} cycle/m")


def zero_road(duration_s: float, rate_hz: float) -> RoadInput:
    """A perfectly smooth road."""
    t = time_grid(duration_s, rate_hz)
    z = np.zeros_like(t)
    return RoadInput(t_s=t, front_m=z, rear_m=z, front_rate_mps=z, rear_rate_mps=z, rear_delay_s=0.0,
                     description="smooth")


def step_road(duration_s: float, rate_hz: float, height_m: float, start_s: float = 0.0) -> RoadInput:
    """The road under both axles rises by ``height_m`` at ``start_s`` (a uniform step: docs/model.md §9's invariant,
    the body settles at z = -U, theta = 0). The rate is 0: the step is a jump at a sample instant."""
    t = time_grid(duration_s, rate_hz)
    u = np.where(t >= start_s, float(height_m), 0.0)
    z = np.zeros_like(t)
    return RoadInput(t_s=t, front_m=u, rear_m=u, front_rate_mps=z, rear_rate_mps=z, rear_delay_s=0.0,
                     description=f"uniform step {height_m:g} m at {start_s:g} s")
