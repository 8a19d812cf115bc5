"""Observed modes, ROS-free (docs/model.md §10): from a window
of IMU data (vertical specific force and pitch rate at >= 100 Hz), what the truck's bounce and pitch modes are
doing, without a model of it.

``modes``     the typed results (``ModalEstimate`` of ``ObservedMode``s with their ``Stabilisation`` evidence) and
              the bounce/pitch label by shape (docs/model.md §7.10)
``ssi``       ``identify_modes``: covariance-driven stochastic subspace identification with a stabilisation check
              across model orders; frequency, damping ratio, shape and their 1-sigma uncertainty (jackknife)
``envelope``  ``envelope_growth``: the growing-envelope hop detector (band-pass at a modal frequency, envelope,
              log-slope over a few cycles, a stated threshold) and ``hop_detected``, the hop rule's observation half
              (observed damping < 0 or a growing envelope)
``truth``     known-truth windows: the simulator's truck at a set damping ratio, its labelled modes from the
              model's eigenvalues, the IMU window it produces (for tests and bench/modal_id_bench.py)

Numpy and scipy only. Bad windows (too short, NaN/inf, constant, nothing stable) give a result with a reason,
never an exception. ``modes``, ``ssi`` and ``envelope`` import nothing of hop_monitor's other layers; ``truth``
imports the model's and the simulator's public names. Other layers import this package's public names
from here (``from hop_monitor.observe import identify_modes``), which load on first use (as ``hop_monitor.sim``).
"""

from __future__ import annotations

from ..lazy import lazy_exports

_PUBLIC = {
    "modes": ("BOUNCE", "PITCH", "OTHER", "MODE_LABELS", "Stabilisation", "ObservedMode", "ModalEstimate",
              "pitch_index", "label_modes"),
    "ssi": ("ModalIdOptions", "identify_modes", "REFERENCE_WHEELBASE_M"),
    "envelope": ("EnvelopeOptions", "HorizonFit", "EnvelopeGrowth", "envelope_growth", "hop_detected"),
    "truth": ("ModelMode", "model_modes", "passive_truck_at_zeta", "imu_window", "DEFAULT_IMU_NOISE",
              "REFERENCE_PAYLOAD_KG"),
}
__getattr__, __dir__, __all__ = lazy_exports(__name__, globals(), _PUBLIC)
