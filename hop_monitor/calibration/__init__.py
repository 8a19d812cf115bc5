"""Calibration (docs/model.md §12, ROS-free): this truck's model from its IMU's observed modes.

``observations``  a recording's observed modes window by window, with the operating points of each window
                  (``gather_observations`` -> ``ObservationSet`` of ``ModeObservation``)
``parameters``    the parameters fitted (``fit_parameters``: tyre damping, stiffness or table scale, I_yy)
``fit``           the weighted least-squares fit, its intervals and identifiability (``calibrate`` ->
                  ``CalibrationResult``; ``predict``: the model's modes for the observations)
``truck_file``    the calibrated params file with its provenance (``write_truck_file``)
``cli_calibrate`` ``hop-monitor calibrate``

Public API: each module's ``__all__``, re-exported here except the CLI.
"""

from .fit import (BOOTSTRAP_RESAMPLES, BOUND_FACTOR, GATE_FRACTION, ZETA_READ_LIMIT, PINNED_HALF_WIDTH, PRIOR_FACTOR, CalibrationResult, FittedParameter,
                  ObservationFit, calibrate, gate, predict, truck_with)
from .observations import (DEFAULT_WINDOW_S, ModeObservation, ObservationSet, RecordingSpan, WindowOperatingPoints,
                           gather_observations)
from .parameters import FitParameter, fit_parameters
from .truck_file import write_truck_file

__all__ = ["BOOTSTRAP_RESAMPLES", "ZETA_READ_LIMIT", "BOUND_FACTOR", "GATE_FRACTION", "PINNED_HALF_WIDTH", "PRIOR_FACTOR", "CalibrationResult",
           "FittedParameter", "ObservationFit", "calibrate", "gate", "predict", "truck_with", "DEFAULT_WINDOW_S",
           "ModeObservation", "ObservationSet", "RecordingSpan", "WindowOperatingPoints", "gather_observations",
           "FitParameter", "fit_parameters", "write_truck_file"]
