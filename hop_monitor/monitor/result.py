"""``CycleResult``: everything one monitor cycle publishes, its text built on first use."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Callable

from ..model.stability import DiagnosticLevel, StabilityClass

if TYPE_CHECKING:
    from .batches import CycleContext
    from .status import InputStatus, Mode, StatusText

__all__ = ["CycleResult"]


class CycleResult:
    """Everything one cycle publishes. The numbers are set when the cycle runs; the text (message,
    key-values, input statuses) and the labelled modes are built from them on first use, so an
    offline replay pays for them only where it shows them: ``text(result, context)`` and
    ``modes(result, context)`` build them (``status``), from the cycle's ``batches.CycleContext``."""

    __slots__ = ("time_s", "verdict", "raw_class", "margin", "robust_margin", "zeta_min", "frequency_hz",
                 "growth_rate_per_s", "max_safe_speed_mps", "level", "speed_mps", "accel_mps2", "grade_rad",
                 "payload_kg", "alarm", "observed", "_text", "_modes", "_context", "_built", "_mode_list")

    def __init__(self, time_s: float, verdict: StabilityClass, raw_class: StabilityClass, margin: float,
                 robust_margin: float, zeta_min: float, frequency_hz: float, growth_rate_per_s: float,
                 max_safe_speed_mps: float, level: DiagnosticLevel, speed_mps: float = math.nan,
                 accel_mps2: float = math.nan, grade_rad: float = math.nan, payload_kg: float = math.nan,
                 text: Callable[["CycleResult", "CycleContext"], "StatusText"] | None = None,
                 modes: Callable[["CycleResult", "CycleContext"], tuple["Mode", ...]] | None = None,
                 context: "CycleContext | None" = None, alarm: bool = False) -> None:
        self.time_s, self.verdict, self.raw_class = time_s, verdict, raw_class
        self.margin, self.robust_margin, self.zeta_min = margin, robust_margin, zeta_min
        self.frequency_hz, self.growth_rate_per_s, self.max_safe_speed_mps = frequency_hz, growth_rate_per_s, \
            max_safe_speed_mps
        self.level = level
        self.speed_mps, self.accel_mps2, self.grade_rad, self.payload_kg = speed_mps, accel_mps2, grade_rad, payload_kg
        self._text, self._modes, self._context = text, modes, context
        self.alarm = alarm  # the debounced warning (Hysteresis.active) is raised
        # the latest observed modes (monitor.observed.ObservedModes) when an IMU is watched: whoever runs the
        # ImuTracker (the node, the replay) attaches its last update, and /diagnostics shows it beside the model
        self.observed = None
        self._built: StatusText | None = None
        self._mode_list: tuple[Mode, ...] | None = None

    def _build(self) -> "StatusText":
        if self._built is None:
            if self._text is None:
                from .status import StatusText
                self._built = StatusText("", {}, ())
            else:
                self._built = self._text(self, self._context)
            self._text = None
            if self._modes is None:
                self._context = None  # both built: the batch it points into may go
        return self._built

    @property
    def modes(self) -> tuple["Mode", ...]:
        if self._mode_list is None:
            self._mode_list = self._modes(self, self._context) if self._modes else ()
            self._modes = None
            if self._text is None:
                self._context = None
        return self._mode_list

    @property
    def message(self) -> str:
        return self._build().message

    @property
    def values(self) -> dict[str, str]:
        return self._build().values

    @property
    def inputs(self) -> tuple["InputStatus", ...]:
        return self._build().inputs
