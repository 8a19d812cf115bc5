"""The 3-DOF power-hop model (docs/model.md), ROS-free.

``params``           the parameter schema: every setting declared once (name, type, unit, range, default)
``truck``            the truck description (``TruckDescription``) and its ``VehicleParams`` per payload
                     (``at_payload``) and per operating point (``at_operating_point``: load-dependent tyres)
``tyres``            tyre stiffness from a load-deflection table (§11): ``LoadDeflectionTable``, ``TyreStiffness``
``operating_point``  speed, grade, payload, acceleration -> loads, traction, slip (§2) and feasibility
``dynamics``         M, C, K and the state matrix (§3)
``stability``        eigenvalues -> damping-ratio margin and verdict (§4), vectorised
``routh``            compiled Routh-Hurwitz kernels: the quintic and its monic form, the rotation's cos table,
                     the Hurwitz and sector tests (each once), bisection for zeta_min
``uncertainty``      the robust margin's uncertainty set (``UncertaintySet``: levels, kernel multipliers, members)
``margins``          the compiled per-cycle safe-speed scan and robust margin
``point``            one operating point evaluated for ``hop-monitor point`` (``PointReport``)

The model imports nothing else of hop_monitor but ``errors``. Other layers import its public names from
the modules above (each module's ``__all__``), e.g. ``from hop_monitor.model.stability import evaluate``.
"""
