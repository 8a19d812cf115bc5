"""The verdict's hysteresis: debounce the alarm, not the truth (README "Hysteresis", docs/reliability.md)."""

from __future__ import annotations

from ..model.stability import DiagnosticLevel, StabilityClass

__all__ = ["Hysteresis"]


class Hysteresis:
    """Debounce the alarm, not the truth (README "Hysteresis", docs/reliability.md).

    The *verdict* never claims more safety than the margin shows: a cycle whose margin is
    <= 0 is never STABLE. It enters the warning band (POTENTIALLY_UNSTABLE) on the first such
    cycle, UNSTABLE at once on a growing mode, and leaves the band only after ``exit_cycles``
    consecutive cycles with margin >= ``hysteresis`` (and > 0), so it does not flap while the
    margin dithers about zero. UNSTABLE is held for ``exit_cycles`` cycles without a growing mode.

    The *alarm* (``active``: the diagnostic WARN/ERROR, a warning episode) is what is debounced:
    it is raised after ``enter_cycles`` consecutive cycles in the band (at once for UNSTABLE) and
    cleared with the band. Until then a POTENTIALLY_UNSTABLE verdict is reported at level OK.

    STALE and INFEASIBLE pass through and freeze the counters; a band or alarm stays across them,
    except across a standstill (``reset``: a stopped truck cannot hop, and a dump or a loading
    changes the truck)."""

    def __init__(self, enter_cycles: int, exit_cycles: int, hysteresis: float) -> None:
        self.enter_cycles, self.exit_cycles, self.hysteresis = enter_cycles, exit_cycles, hysteresis
        self.reset()

    def reset(self) -> None:
        self.in_band = False  # the verdict shows POTENTIALLY_UNSTABLE or UNSTABLE
        self.active = False  # the alarm (WARN/ERROR) is raised
        self.unstable = False
        self._enter = 0
        self._exit = 0
        self._calm = 0

    def step(self, raw: StabilityClass, margin: float) -> StabilityClass:
        if raw in (StabilityClass.STALE, StabilityClass.INFEASIBLE):
            self._enter = self._exit = self._calm = 0
            return raw
        if raw == StabilityClass.UNSTABLE:
            self.in_band = self.active = self.unstable = True
            self._enter = self._exit = self._calm = 0
            return raw
        if self.unstable:
            self._calm += 1
            if self._calm < self.exit_cycles:
                return StabilityClass.UNSTABLE
            self.unstable, self._calm = False, 0
        clear = raw == StabilityClass.STABLE and margin > 0.0 and margin >= self.hysteresis
        if raw == StabilityClass.POTENTIALLY_UNSTABLE:
            self.in_band = True
            self._enter += 1
            if self._enter >= self.enter_cycles:
                self.active = True
        else:
            self._enter = 0
        if not self.in_band:
            return StabilityClass.STABLE
        self._exit = self._exit + 1 if clear else 0
        if self._exit >= self.exit_cycles:
            self.in_band = self.active = False
            self._exit = 0
            return StabilityClass.STABLE
        return StabilityClass.POTENTIALLY_UNSTABLE

    def level(self, verdict: StabilityClass) -> DiagnosticLevel:
        """The diagnostic level of a verdict this state machine gave: ERROR for UNSTABLE, WARN for
        POTENTIALLY_UNSTABLE once the alarm is raised, else OK."""
        if verdict == StabilityClass.UNSTABLE:
            return DiagnosticLevel.ERROR
        if verdict == StabilityClass.POTENTIALLY_UNSTABLE and self.active:
            return DiagnosticLevel.WARN
        return DiagnosticLevel.OK

