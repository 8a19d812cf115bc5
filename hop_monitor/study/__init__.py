"""The offline sensitivity study (docs/model.md §5), ROS-free.

``sweep``  the grid of cases (``load_grid``, presets ``thesis`` / ``physical``), classified in parallel
           chunks by the compiled Routh-Hurwitz kernels (``run_sweep`` -> ``SweepResult``; resumable, a
           chunk is a ``ChunkResult`` with ``CHUNK_SCHEMA`` in the resume fingerprint; local workers or Dask)
``plots``  the study's and the replay's figures (``sweep_histograms``, ``root_locus``, ``replay_report``;
           matplotlib, Agg)

Public API: each module's ``__all__``. Nothing is re-exported here, so that importing the study does not
import matplotlib: ``from hop_monitor.study.sweep import run_sweep, load_grid``.
"""

__all__: list[str] = []  # see above: the modules' own __all__
