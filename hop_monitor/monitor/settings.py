"""The monitor's settings, derived from the parameter schema (``model.params``), and its fixed limits.

Each ``MonitorSettings`` field names the parameter it comes from; its default is that parameter's
declared default (``params.spec(name).default``), so a setting is declared once, in the schema.
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields
from typing import Any, Mapping

from ..model.params import spec
from ..model.stability import ModelOptions

__all__ = ["MonitorSettings", "BACKWARD_JUMP_S", "STANDSTILL_ENTER_MPS", "STANDSTILL_EXIT_MPS", "MAX_ACCEL_MPS2",
           "REJECT_WINDOW_S"]

BACKWARD_JUMP_S = 0.5  # the clock going back more than this resets filters and hysteresis
# Standstill band (m/s): below ENTER the truck counts as stopped until it passes EXIT, so a
# noisy speed near zero does not flap between "standstill" and a verdict.
STANDSTILL_ENTER_MPS, STANDSTILL_EXIT_MPS = 0.5, 1.0
# A haul truck's longitudinal acceleration stays well inside this (m/s^2); a larger filter rate is a
# start-up or sensor transient, clipped before it enters the operating point (and reported).
MAX_ACCEL_MPS2 = 5.0
REJECT_WINDOW_S = 10.0  # an input's "many rejected" warning counts this much recent clock time

_PARAM = "param"  # a field's metadata key: the parameter it is read from


def _param(name: str) -> Any:
    """A settings field read from parameter ``name``, with that parameter's declared default."""
    return field(default=spec(name).default, metadata={_PARAM: name})


@dataclass(frozen=True)
class MonitorSettings:
    """Monitor and model settings: each field is one parameter (``monitor.*``, ``estimator.backend``,
    ``input.speed_kind``), with the schema's default."""

    zeta_sm: float = _param("monitor.zeta_sm")
    full_pitch: bool = _param("monitor.full_pitch_equation")  # docs/model.md eq. 3.8, §7.6: the rigorous form
    power_includes_slip: bool = _param("monitor.power_check_includes_slip")
    use_acceleration: bool = _param("monitor.use_acceleration")
    input_timeout_s: float = _param("monitor.input_timeout_s")
    diagnostics_period_s: float = _param("monitor.diagnostics_period_s")
    enter_cycles: int = _param("monitor.enter_cycles")
    exit_cycles: int = _param("monitor.exit_cycles")
    hysteresis: float = _param("monitor.hysteresis")
    top_speed_mps: float = _param("monitor.top_speed_mps")
    safe_speed_steps: int = _param("monitor.safe_speed_steps")
    uncertainty_fraction: float = _param("monitor.uncertainty_fraction")
    uncertainty_levels: int = _param("monitor.uncertainty_levels")
    estimator_backend: str = _param("estimator.backend")  # filterpy (the node's default) or compiled
    speed_kind: str = _param("input.speed_kind")  # the speed input is a ground or a wheel-based speed
    # an input fixed by a parameter instead of read from its topic (channels.InputChannel.fixed_si)
    speed_source: str = _param("input.speed_source")
    speed_fixed_mps: float = _param("input.speed_fixed_mps")
    grade_source: str = _param("input.grade_source")
    grade_fixed_percent: float = _param("input.grade_fixed_percent")
    payload_source: str = _param("input.payload_source")
    payload_fixed_t: float = _param("input.payload_fixed_t")

    def as_params(self) -> dict[str, Any]:
        """Parameter name -> value, for every field (the inverse of ``from_params``)."""
        return {param: getattr(self, name) for param, name in self.param_names().items()}

    @classmethod
    def param_names(cls) -> dict[str, str]:
        """Parameter name -> field name, for every field."""
        return {f.metadata[_PARAM]: f.name for f in fields(cls)}

    @classmethod
    def from_params(cls, params: Mapping[str, Any]) -> "MonitorSettings":
        """The settings a dotted-name parameter mapping gives (parameters it lacks keep their defaults;
        parameters that are not settings, ``monitor.rate_hz`` or ``truck.*``, are ignored)."""
        return cls(**{name: params[param] for param, name in cls.param_names().items() if param in params})

    @property
    def model_options(self) -> ModelOptions:
        # Onboard the power check is advisory: the truck *is* at that speed.
        return ModelOptions(zeta_sm=self.zeta_sm, full_pitch=self.full_pitch,
                            power_includes_slip=self.power_includes_slip, power_limit_infeasible=False,
                            speed_kind=self.speed_kind)
