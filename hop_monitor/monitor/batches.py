"""The typed records a batch of monitor cycles passes from step to step (decide -> evaluate -> conclude),
and the named indices into the filters' sample and counter arrays.

A batch is one cycle (the node's ``step``) or a whole bag (``run_offline``); arrays have the batch's
cycles first. Inputs are in ``channels.INPUT_NAMES`` order, sample fields in ``estimator.SAMPLE_FIELDS``
order, counters in ``estimator.COUNT_FIELDS`` order: the indices below are looked up by name.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass, field
from typing import Any, Mapping

import numpy as np
from numpy.typing import NDArray

from ..model.stability import Verdict
from ..model.truck import VehicleParams
from .channels import INPUT_NAMES
from .estimator import COUNT_FIELDS, REJECT_REASONS, SAMPLE_FIELDS
from .settings import MonitorSettings

__all__ = ["CycleKind", "SPEED_INPUT", "GRADE_INPUT", "PAYLOAD_INPUT", "SAMPLE_VALUE", "SAMPLE_RATE",
           "SAMPLE_AGE_S", "SAMPLE_ARRIVAL_RATE_HZ", "COUNT_ACCEPTED", "COUNT_STEPS", "COUNT_REJECTED",
           "InputReadings", "Decisions", "DecisionColumns", "Evaluation", "EvaluationFailure", "SplitEvaluation",
           "MonitorCounters", "StatusFacts", "CycleContext"]

# inputs, sample fields and counters by name
SPEED_INPUT, GRADE_INPUT, PAYLOAD_INPUT = (INPUT_NAMES.index(n) for n in ("speed", "grade", "payload"))
SAMPLE_VALUE, SAMPLE_RATE, SAMPLE_AGE_S, SAMPLE_ARRIVAL_RATE_HZ = (
    SAMPLE_FIELDS.index(f) for f in ("value", "rate", "age_s", "arrival_rate_hz"))
COUNT_ACCEPTED, COUNT_STEPS = COUNT_FIELDS.index("accepted"), COUNT_FIELDS.index("steps")
# the reject counters, one per estimator.REJECT_REASONS in that order
COUNT_REJECTED = slice(COUNT_FIELDS.index(REJECT_REASONS[0]), COUNT_FIELDS.index(REJECT_REASONS[-1]) + 1)
assert COUNT_FIELDS[COUNT_REJECTED] == REJECT_REASONS


class CycleKind(enum.IntEnum):
    """What a cycle needs, decided before any model work."""

    STALE = 0  # an input is missing or too old: no verdict
    STANDSTILL = 1  # the truck stands: no power hop possible
    EVALUATE = 2  # the model runs at the cycle's operating point


@dataclass(slots=True)
class InputReadings:
    """The filters at each of a batch's n cycles: shapes (n, inputs, ...)."""

    samples: NDArray[np.float64]  # (n, inputs, SAMPLE_FIELDS): value, rate, std, age_s, arrival_rate_hz
    have: NDArray[np.bool_]  # (n, inputs): the filter has an estimate
    counts: NDArray[np.int64]  # (n, inputs, COUNT_FIELDS): lifetime counters
    recent: NDArray[np.int64]  # (n, inputs, COUNT_FIELDS): their growth over the last REJECT_WINDOW_S
    arriving: NDArray[np.int64]  # (n, inputs, COUNT_FIELDS): their growth over the last input timeout


@dataclass(slots=True)
class Decisions:
    """``Monitor._decide`` for a batch of n cycles: each cycle's kind and operating point, shapes (n,)."""

    now_s: NDArray[np.float64]
    kind: NDArray[np.int64]  # CycleKind
    speed_mps: NDArray[np.float64]  # NaN unless fresh
    accel_mps2: NDArray[np.float64]  # the speed filter's rate, clipped to +-MAX_ACCEL_MPS2 (0 without use_acceleration)
    grade_rad: NDArray[np.float64]
    payload_kg: NDArray[np.float64]  # clipped to [0, MAX_PAYLOAD_FRACTION x capacity]
    accel_clipped: NDArray[np.bool_]  # the rate was beyond +-MAX_ACCEL_MPS2

    def columns(self) -> "DecisionColumns":
        """The same, as Python lists, for the per-cycle conclusion."""
        return DecisionColumns(self.now_s.tolist(), self.kind.tolist(), self.speed_mps.tolist(),
                               self.accel_mps2.tolist(), self.grade_rad.tolist(), self.payload_kg.tolist(),
                               self.accel_clipped.tolist())


@dataclass(slots=True)
class DecisionColumns:
    """``Decisions`` as Python lists (one Python number per cycle)."""

    now_s: list[float]
    kind: list[int]
    speed_mps: list[float]
    accel_mps2: list[float]
    grade_rad: list[float]
    payload_kg: list[float]
    accel_clipped: list[bool]


@dataclass(slots=True)
class Evaluation:
    """``Monitor._evaluate`` for a batch of cycles: the core's verdict and the compiled scan and robust
    margin, row by row (Python lists: one number per row)."""

    verdict: Verdict  # stability.finish: operating point, matrices, eigenvalues
    state_matrix: NDArray[np.float64]  # (rows, 6, 6) A of docs/model.md §3, for the mode labels
    vehicle: VehicleParams  # the truck at each row's payload
    margin: list[float]  # zeta_min - zeta_SM
    robust_margin: list[float]  # worst margin over the uncertainty set
    zeta_min: list[float]
    frequency_hz: list[float]  # of the least-damped mode
    growth_rate_per_s: list[float]  # its sigma
    max_safe_speed_mps: list[float]  # NaN when no scanned speed is clear
    stability_class: list[int]  # StabilityClass values
    flags: list[int]  # Feasibility bits
    eig: Any = None  # np.linalg.eig(state_matrix), on first use (the mode labels)


@dataclass(slots=True)
class EvaluationFailure:
    """The model failed on a one-row batch (an eigen-solve, non-finite numbers)."""

    error: BaseException


@dataclass(slots=True)
class SplitEvaluation:
    """The model failed on a batch: each row evaluated on its own."""

    parts: list["Evaluation | EvaluationFailure"]


@dataclass(slots=True)
class MonitorCounters:
    """The monitor's counters as they were at a cycle (its diagnostics key-values)."""

    clock_resets: int
    eigen_failures: int
    warning_active: bool  # Hysteresis.active


@dataclass(frozen=True, slots=True)
class StatusFacts:
    """What the wording quotes besides the cycle: the settings and the truck's numbers (fixed between
    setting changes)."""

    settings: MonitorSettings
    power_max_w: float  # the truck's rated driving power
    scan_start_mps: float  # the safe-speed scan's first speed: SCAN_START_SPEED_MPS, or the top speed if lower
    fixed_inputs: Mapping[str, str] = field(default_factory=dict)  # input fixed by a parameter -> what it says


@dataclass(slots=True)
class CycleContext:
    """What one cycle's text is built from, on first use (``status``): the batch's readings and
    decisions, the cycle's index in them, its evaluation row, and the counters then."""

    facts: StatusFacts
    readings: InputReadings
    decisions: DecisionColumns
    cycle: int  # index in readings and decisions
    counters: MonitorCounters
    evaluation: "Evaluation | EvaluationFailure | None" = None
    row: int = 0  # index in evaluation
