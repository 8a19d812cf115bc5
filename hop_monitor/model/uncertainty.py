"""The robust margin's uncertainty set (docs/model.md §7.9): which variants of the truck it covers.

Each uncertain quantity is scaled by one of ``L`` levels spread over 1 -/+ ``fraction``: the front and
rear tyre stiffness, the tyre damping (both axles together), I_yy and the CG height, so L^5 members.
The compiled kernels (``margins.robust_worst_zeta``) take the set as the CG-height ``levels`` times the
``inner`` multipliers of the other four (``member_multipliers``); member ``ih * L^4 + j`` is CG height
x levels[ih] and the rest x inner[:, j]. ``UncertaintySet`` holds both forms and the members as
named columns in that order, and applies members to a ``VehicleParams`` (for the eigenvalue route).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from .truck import VehicleParams

__all__ = ["UncertaintySet", "MemberMultipliers", "member_multipliers", "uncertainty_levels"]


def uncertainty_levels(fraction: float, levels: int) -> NDArray[np.float64]:
    """(levels,) multipliers evenly spread over [1 - fraction, 1 + fraction]; one level: just 1."""
    return np.linspace(1 - fraction, 1 + fraction, levels) if levels > 1 else np.ones(1)


def member_multipliers(levels: NDArray[np.float64]) -> NDArray[np.float64]:
    """(4, L^4) multipliers of (front tyre stiffness, rear tyre stiffness, tyre damping, I_yy) of the
    inner members; ``margins.robust_worst_zeta`` pairs each with every CG-height level (member index
    ih * L^4 + j)."""
    grid = np.meshgrid(*([levels] * 4), indexing="ij")
    return np.ascontiguousarray(np.stack([g.ravel() for g in grid]))


@dataclass(frozen=True, slots=True, eq=False)
class MemberMultipliers:
    """Each member's multipliers, (n,) each, in the kernel's member order."""

    k_front: NDArray[np.float64]  # front tyre stiffness
    k_rear: NDArray[np.float64]  # rear tyre stiffness
    damping: NDArray[np.float64]  # tyre damping, front and rear together
    iyy: NDArray[np.float64]  # pitch inertia I_yy
    cg_height: NDArray[np.float64]  # CG height h


@dataclass(frozen=True, slots=True, eq=False)
class UncertaintySet:
    """The set of ``build(fraction, levels)``: its levels (L,), the kernel's inner multipliers (4, L^4)
    and its L^5 members as named columns (kernel member order)."""

    fraction: float
    levels: NDArray[np.float64]
    inner: NDArray[np.float64]
    members: MemberMultipliers

    @classmethod
    def build(cls, fraction: float, levels: int) -> "UncertaintySet":
        """``levels`` levels over 1 -/+ ``fraction`` (monitor.uncertainty_fraction, monitor.uncertainty_levels)."""
        lv = uncertainty_levels(fraction, levels)
        inner = member_multipliers(lv)
        n_in = inner.shape[1]
        outer = np.repeat(lv, n_in)  # member ih * n_in + j: CG height level ih ...
        tiled = np.tile(inner, (1, lv.size))  # ... and inner member j
        members = MemberMultipliers(*(np.ascontiguousarray(tiled[k]) for k in range(4)),
                                    cg_height=np.ascontiguousarray(outer))
        return cls(float(fraction), lv, inner, members)

    @property
    def size(self) -> int:
        """Number of members, L^5."""
        return int(self.members.cg_height.size)

    def apply(self, vp: VehicleParams, which: NDArray[np.bool_] | NDArray[np.intp] | slice = slice(None)) -> VehicleParams:
        """The truck ``vp`` (one case: scalar fields) as the members ``which`` (a mask or indices over the
        members, default all): a VehicleParams whose scaled fields have one entry per member."""
        f = self.members
        d = f.damping[which]
        return vp.replace(k_front_n_per_m=vp.k_front_n_per_m * f.k_front[which],
                          k_rear_n_per_m=vp.k_rear_n_per_m * f.k_rear[which],
                          c_front_n_s_per_m=vp.c_front_n_s_per_m * d, c_rear_n_s_per_m=vp.c_rear_n_s_per_m * d,
                          iyy_kg_m2=vp.iyy_kg_m2 * f.iyy[which], h_m=vp.h_m * f.cg_height[which])
