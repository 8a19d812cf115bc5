"""Typed results of the output-only modal identification, and the bounce/pitch label of an observed mode.

An observed mode is what ``ssi.identify_modes`` finds in a window of IMU data (docs/model.md §10
"Output-only modal identification"): its frequency (docs/model.md eq. 4.2: f = |omega| / 2 pi of the pole
s = sigma + j omega), damping ratio (eq. 4.1: zeta = -sigma / |s|), their 1-sigma uncertainties, the shape
(the pole's output vector C psi per channel, in the channels' own units) and the stabilisation evidence.

Label (docs/model.md §7.10, the model's own rule on its eigenvectors): **pitch** if |theta| L/2 exceeds |z|,
**bounce** otherwise. From the IMU channels (vertical specific force f_z, pitch rate theta'), at a pole of
angular frequency w: |z| = |f_z| / w^2 (an accelerometer at the CG) and |theta| = |theta'| / w, so the
pitch index |theta| L/2 / |z| = |theta'| w (L/2) / |f_z|.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

__all__ = ["BOUNCE", "PITCH", "OTHER", "MODE_LABELS", "Stabilisation", "ObservedMode", "ModalEstimate",
           "pitch_index", "label_modes"]

BOUNCE, PITCH, OTHER = "bounce", "pitch", "other"
MODE_LABELS = (BOUNCE, PITCH, OTHER)  # OTHER: a stable physical pole beyond the model's two oscillatory modes


@dataclass(frozen=True, slots=True)
class Stabilisation:
    """The evidence that a pole is physical: the model orders at which it was stable (frequency, damping ratio
    and shape within tolerance of the previous order's nearest pole), and the spread over those orders."""

    orders: tuple[int, ...]  # model orders n (state dimension) at which the pole was stable
    orders_tried: tuple[int, ...]  # every order of the diagram
    frequency_spread_hz: float  # max - min over the stable orders
    zeta_spread: float
    correlation_share: float  # the mode's share of the lag-1 output correlation (median over the orders): noise ~ 0

    @property
    def n_stable(self) -> int:
        return len(self.orders)


@dataclass(frozen=True, slots=True)
class ObservedMode:
    """One physical mode of the window (docs/model.md eqs. 4.1, 4.2)."""

    label: str  # "bounce", "pitch" (docs/model.md §7.10) or "other"
    frequency_hz: float  # |omega| / 2 pi, the damped frequency (eq. 4.2; the model's and the simulator's convention)
    frequency_std_hz: float  # 1 sigma (delete-a-block jackknife over the window's blocks; NaN if it could not)
    zeta: float  # -sigma / |s| (eq. 4.1); < 0: a growing oscillation
    zeta_std: float  # 1 sigma
    natural_frequency_hz: float  # |s| / 2 pi
    growth_rate_per_s: float  # sigma = Re s (eq. 4.2's growth rate)
    shape: NDArray[np.complex128]  # (channels,): C psi in the channels' units, largest |entry| real positive
    pitch_index: float  # |theta| L/2 / |z| (module docstring); > 1: pitch
    stabilisation: Stabilisation


@dataclass(frozen=True, slots=True)
class ModalEstimate:
    """The modes found in one window. ``ok`` False: no mode, and ``reason`` says why (too short, non-finite,
    constant, nothing stabilised...). The window's facts are filled either way."""

    modes: tuple[ObservedMode, ...]
    reason: str  # "" when ok
    duration_s: float
    rate_hz: float  # the input's sample rate
    analysis_rate_hz: float  # after decimation (NaN if it never got that far)
    channels: int
    orders_tried: tuple[int, ...] = field(default=())
    elapsed_s: float = math.nan  # wall time of the identification

    @property
    def ok(self) -> bool:
        return not self.reason and bool(self.modes)

    def mode(self, label: str) -> ObservedMode | None:
        """The mode with ``label`` (the first, if several), or None."""
        return next((m for m in self.modes if m.label == label), None)

    @property
    def min_zeta(self) -> float:
        """The least observed damping ratio (NaN if no mode): < 0 is the hop rule's "observed damping < 0"."""
        return min((m.zeta for m in self.modes), default=math.nan)


def pitch_index(shape: NDArray[np.complex128], omega_rad_s: float, half_wheelbase_m: float,
                accel_channel: int = 0, pitch_rate_channel: int = 1) -> float:
    """|theta| L/2 / |z| of a pole from its IMU shape (module docstring): |theta'| w (L/2) / |f_z|."""
    a = abs(shape[accel_channel])
    q = abs(shape[pitch_rate_channel]) * omega_rad_s * half_wheelbase_m
    if a == 0.0:
        return math.inf if q > 0.0 else math.nan
    return float(q / a)


def label_modes(pitch_indices: list[float], shares: list[float] | None = None) -> list[str]:
    """Labels for the physical modes of one window, ordered as ``pitch_indices``. The model's rule (index > 1:
    pitch); when that gives two modes one label (an IMU off the CG, a strongly coupled operating point), the two
    most extreme indices take "pitch" (largest) and "bounce" (smallest); any further mode is "other". With
    ``shares`` (each mode's share of the lag-1 correlation, ``Stabilisation.correlation_share``) and modes on both
    sides of 1, each label goes to the side's mode that carries the most correlation instead: a spurious pole
    that stabilised beside the bounce mode is then "other" even when its shape reads more vertical."""
    r = np.nan_to_num(np.asarray(pitch_indices, dtype=np.float64), nan=0.0)
    labels = [PITCH if x > 1.0 else BOUNCE for x in r]
    if len(labels) < 2 or (len(labels) == 2 and labels.count(PITCH) == 1):
        return labels
    if shares is not None and 0 < labels.count(PITCH) < len(labels):
        w = np.nan_to_num(np.asarray(shares, dtype=np.float64), nan=0.0)
        out = [OTHER] * len(labels)
        for label in (PITCH, BOUNCE):
            side = [i for i, x in enumerate(labels) if x == label]
            out[max(side, key=lambda i: w[i])] = label
        return out
    order = np.argsort(r, kind="stable")
    labels = [OTHER] * len(labels)
    labels[int(order[-1])] = PITCH
    labels[int(order[0])] = BOUNCE
    return labels
