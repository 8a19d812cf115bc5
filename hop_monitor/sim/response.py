"""The 3-DOF time response about an operating point, driven by the road (docs/model.md §3, §9).

The equations are the model's own: M, C, K from ``dynamics.matrices`` at an operating point from
``operating_point.operating_point`` (or the passive truck's ``dynamics.tyre_matrices``, eq. 3.9), and the
5-state form ``dynamics.state_matrix`` (eq. 3.7) on y = (z, theta, z', theta', x'). Nothing here writes
an entry of M, C or K again.

**Road input.** A tyre's deflection is its axle's downward displacement plus the road elevation under it
(docs/model.md §9): front delta_f = z - a theta + u_f, rear delta_r = z + b theta + u_r. So the road at a
contact patch enters exactly as a body bounce z would at that patch. The model's matrices are affine
in each axle's k and c (docs/model.md eq. 4.12); the front tyres' share of K is
K - K(k_f = 0) = k_f g_f w_f^T (w_f = (1, -a), g_f: the generalised force (z, theta, x) per newton of
front tyre force, with the traction and rolling-resistance shares that ride on the normal load), and
likewise for C and for the rear. Hence

    M q'' + C q' + K q = B_k u + B_c u',   u = (u_f, u_r),
    B_k = -[K_front(:, 1), K(:, 1) - K_front(:, 1)],   B_c = -[C_front(:, 1), C(:, 1) - C_front(:, 1)]

(column 1 = the z column). The rear column is everything in K's z column that is not the front tyres':
the rear tyres and, with the full pitch equation (eq. 3.8), the drive force's arm (h - z - u_r: the road
under the rear contact patch shortens it as z does). A uniform step u_f = u_r = U is then exactly
-K(:, 1) U, balanced by z = -U, theta = 0, x' = 0: the body rises by U (docs/model.md §9's invariant).

**Lift-off** (optional). A tyre's normal force N0 + k delta + c delta' never pulls: it is clipped at
zero, and its generalised force g (N - N0) follows. Airborne, the static load's share becomes gravity's
pull. The axle's load-proportional terms of K and C (moment arms, the slip coupling G: K - K(N0 = 0)) are
scaled by N / N0, because an axle that carries no load drives nothing and rolls on nothing; without that
the slip coupling keeps pumping energy in while a tyre is airborne and the "limit cycle" grows to metres
(docs/model.md §9). Before any tyre lifts the response differs from the linear one only at second order
in the amplitude.

Linear case: exact first-order-hold discretisation (``scipy.signal.lsim``: the input is linear between
samples). Lift-off: ``scipy.integrate.solve_ivp`` (RK45) with the clipped forces.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Callable

import numpy as np
import scipy.integrate
import scipy.signal
from numpy.typing import NDArray

from ..errors import ConfigError
from ..model.dynamics import Matrices, eigenvalues, matrices, state_matrix, tyre_matrices
from ..model.operating_point import Feasibility, OperatingPoint, equilibrium
from ..model.truck import GRAVITY_MPS2, VehicleParams
from .road import RoadInput

__all__ = ["TyreTerms", "TruckModel", "Response", "truck_model", "passive_model", "simulate", "settled_state",
           "N_STATES", "STATE_NAMES"]

N_STATES = 5
STATE_NAMES = ("z_m", "theta_rad", "z_rate_mps", "theta_rate_rad_s", "x_rate_mps")  # docs/model.md eq. 3.7


@dataclass(frozen=True, slots=True)
class TyreTerms:
    """One axle as it sits in the model's matrices: its tyres' share of K is k g w^T and of C c g w^T; its load's
    share (the terms proportional to the axle's normal load N0: moment arms, the slip coupling G) is
    ``load_stiffness`` / ``load_damping``."""

    stiffness_n_per_m: float  # k_f or k_r, axle total (eq. 1.4)
    damping_n_s_per_m: float  # c_f or c_r
    direction: NDArray[np.float64]  # g (3,): generalised force on (z, theta, x) per N of tyre force (with sign)
    arm: NDArray[np.float64]  # w (2,): tyre deflection per unit (z, theta): (1, -a) front, (1, b) rear
    static_load_n: float  # N_f0 or N_r0: the tyre force at the operating point
    load_stiffness: NDArray[np.float64]  # K - K(N0 = 0) (3, 3)
    load_damping: NDArray[np.float64]  # C - C(N0 = 0) (3, 3)


@dataclass(frozen=True, slots=True)
class TruckModel:
    """The linear system about one operating point, with the road input and the per-axle split for lift-off."""

    matrices: Matrices  # the model's M, C, K (3x3; M as its diagonal)
    state_matrix: NDArray[np.float64]  # A (5, 5), docs/model.md eq. 3.7
    input_matrix: NDArray[np.float64]  # B (5, 4): y' = A y + B (u_f, u_r, u_f', u_r')
    road_stiffness: NDArray[np.float64]  # B_k (3, 2), N/m (N m/m on theta)
    road_damping: NDArray[np.float64]  # B_c (3, 2), N s/m
    front: TyreTerms
    rear: TyreTerms
    residual_stiffness: NDArray[np.float64]  # K minus both axles' shares (3, 3): whatever rides on neither
    residual_damping: NDArray[np.float64]  # C minus both axles' shares (3, 3)
    speed_mps: float  # ground speed V of the operating point (0: a stationary truck)
    grade_rad: float  # beta, positive uphill
    accel_mps2: float  # the operating point's forward acceleration
    wheelbase_m: float  # L = a + b

    @property
    def eigenvalues(self) -> NDArray[np.complex128]:
        """The 5-state eigenvalues (``dynamics.eigenvalues``), what the free response decays or grows by."""
        return eigenvalues(self.state_matrix)

    def rates(self, y: NDArray[np.float64], v: NDArray[np.float64], lift_off: bool) -> tuple[NDArray[np.float64], ...]:
        """dy/dt and the two tyre forces (N, total) for states ``y`` (5, ...) and inputs ``v`` (4, ...).

        Without ``lift_off`` this is the linear system, dy/dt = A y + B v to rounding. With it, each axle's tyre
        force N0 + k delta + c delta' is clipped at 0, and its load's share of K and C (moment arms, the slip
        coupling) is scaled by N / N0: an airborne axle carries no load, drives nothing, rolls on nothing. Each
        axle's road enters wherever the body's z does at that axle (module docstring)."""
        q, dq = y[:2], y[2:]
        qv = y[2:4]
        m = self.matrices.mass_diag
        gen = -(self.residual_stiffness[:, :2] @ q) - self.residual_damping @ dq
        forces = []
        for axle, u, du in ((self.front, v[0], v[2]), (self.rear, v[1], v[3])):
            dyn = axle.stiffness_n_per_m * (axle.arm @ q + u) + axle.damping_n_s_per_m * (axle.arm @ qv + du)
            total = axle.static_load_n + dyn
            load_terms = (axle.load_stiffness[:, :2] @ q + axle.load_damping @ dq
                          + np.multiply.outer(axle.load_stiffness[:, 0], u) + np.multiply.outer(axle.load_damping[:, 0], du))
            if lift_off:
                total = np.maximum(total, 0.0)
                dyn = total - axle.static_load_n
                if axle.static_load_n > 0.0:
                    load_terms = load_terms * (total / axle.static_load_n)
            gen = gen - np.multiply.outer(axle.direction, dyn) - load_terms
            forces.append(total)
        acc = gen / m.reshape((3,) + (1,) * (gen.ndim - 1))
        return np.concatenate([qv, acc], axis=0), forces[0], forces[1]


def _share(full: Matrices, without: Matrices) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    return full.stiffness - without.stiffness, full.damping - without.damping


MatricesOf = Callable[[VehicleParams, float, float], Matrices]  # (truck, front load scale, rear load scale)


def _build(vp: VehicleParams, matrices_of: MatricesOf, load_front_n: float, load_rear_n: float, speed_mps: float,
           grade_rad: float, accel_mps2: float) -> TruckModel:
    mx = matrices_of(vp, 1.0, 1.0)
    a, b = float(vp.a_m), float(vp.b_m)
    axles = []
    for side, arm, load in (("front", (1.0, -a), load_front_n), ("rear", (1.0, b), load_rear_n)):
        k, c = float(getattr(vp, f"k_{side}_n_per_m")), float(getattr(vp, f"c_{side}_n_s_per_m"))
        if not (k > 0.0 and c >= 0.0):
            raise ConfigError(f"{side} tyres: stiffness {k:g} N/m and damping {c:g} N s/m: the simulator needs k > 0, "
                              "c >= 0")
        Ks, Cs = _share(mx, matrices_of(vp.replace(**{f"k_{side}_n_per_m": 0.0, f"c_{side}_n_s_per_m": 0.0}), 1.0, 1.0))
        Kl, Cl = _share(mx, matrices_of(vp, *((0.0, 1.0) if side == "front" else (1.0, 0.0))))
        w = np.array(arm)
        g = Ks[:, 0] / k
        # the model's tyre share must factor as k g w^T (and c g w^T): the road then enters as z does
        if not (np.allclose(Ks[:, :2], k * np.outer(g, w), rtol=1e-9, atol=1e-6 * k)
                and np.allclose(Cs[:, :2], c * np.outer(g, w), rtol=1e-9, atol=1e-6 * max(c, 1.0))
                and not np.any(Ks[:, 2]) and not np.any(Cs[:, 2])):
            raise ConfigError("the model's tyre terms do not factor as k g w^T: the road input cannot be derived")
        axles.append((TyreTerms(stiffness_n_per_m=k, damping_n_s_per_m=c, direction=g, arm=w, static_load_n=float(load),
                                load_stiffness=Kl, load_damping=Cl), Ks, Cs))
    (front, Kf, Cf), (rear, Kr, Cr) = axles
    K, C = mx.stiffness, mx.damping
    # the road under an axle enters as the body's z does there: that axle's tyres' and load's share of K's and C's
    # z column; the rear takes the rest of the z column (so a uniform step is exactly -K(:, 1) U)
    kf0, cf0 = (Kf + front.load_stiffness)[:, 0], (Cf + front.load_damping)[:, 0]
    Bk = -np.column_stack([kf0, K[:, 0] - kf0])
    Bc = -np.column_stack([cf0, C[:, 0] - cf0])
    B = np.zeros((N_STATES, 4))
    B[2:, :2] = Bk / mx.mass_diag[:, None]  # M is diagonal: M^-1 is a division (docs/model.md §3)
    B[2:, 2:] = Bc / mx.mass_diag[:, None]
    residual_K = K - Kf - Kr - front.load_stiffness - rear.load_stiffness
    residual_C = C - Cf - Cr - front.load_damping - rear.load_damping
    return TruckModel(matrices=mx, state_matrix=state_matrix(mx), input_matrix=B, road_stiffness=Bk,
                      road_damping=Bc, front=front, rear=rear, residual_stiffness=residual_K,
                      residual_damping=residual_C, speed_mps=float(speed_mps), grade_rad=float(grade_rad),
                      accel_mps2=float(accel_mps2), wheelbase_m=a + b)


def _scalar_params(vp: VehicleParams) -> VehicleParams:
    arrays = vp.as_arrays()
    if any(np.ndim(getattr(arrays, f)) for f in arrays.__dataclass_fields__):
        raise ConfigError("the simulator takes one truck at one payload, not a batch")
    return vp


def truck_model(vp: VehicleParams, op: OperatingPoint, *, full_pitch: bool = True,
                blocking_flags: int = 0xFF) -> TruckModel:
    """The model's linear system at one operating point (docs/model.md §2-§3). An infeasible point (any of
    ``blocking_flags`` set, e.g. a wheel lift or a speed below the slip model's minimum) raises ConfigError."""
    _scalar_params(vp)
    if np.shape(op.speed_mps) != ():
        raise ConfigError("the simulator takes one operating point, not a batch")
    flags = Feasibility(int(op.flags) & int(blocking_flags))
    if flags != Feasibility.OK:
        raise ConfigError(f"the operating point is infeasible ({flags.describe()}): there is no steady state to "
                          "simulate about")
    def matrices_of(p: VehicleParams, front_load: float, rear_load: float) -> Matrices:
        loaded = dataclasses.replace(op, load_front_n=op.load_front_n * front_load, load_rear_n=op.load_rear_n * rear_load)
        return _squeeze(matrices(p, loaded, full_pitch=full_pitch))

    model = _build(vp, matrices_of, float(op.load_front_n),
                   float(op.load_rear_n), float(op.speed_mps), float(op.grade_rad), float(op.accel_mps2))
    if not np.all(np.isfinite(model.state_matrix)):
        raise ConfigError("the operating point gives non-finite matrices")
    return model


def passive_model(vp: VehicleParams, grade_rad: float = 0.0) -> TruckModel:
    """A stationary truck: tyre springs and dampers only (``dynamics.tyre_matrices``, docs/model.md eq. 3.9), the
    static tyre loads of the truck standing on ``grade_rad`` (eqs. 2.5-2.7 with rho = 0). Speed 0: no road profile
    moves under it, but a prescribed input (e.g. ``road.step_road``) does."""
    _scalar_params(vp)
    m, a, b, h = (float(x) for x in (vp.mass_kg, vp.a_m, vp.b_m, vp.h_m))
    _, N_f, N_r = equilibrium(m * GRAVITY_MPS2, m, 0.0, np.cos(grade_rad), np.sin(grade_rad), a, b, h,
                              h - float(vp.r_front_m), h - float(vp.r_rear_m), 0.0)
    # the passive matrices carry no load terms (eq. 3.9): the load scales change nothing
    return _build(vp, lambda p, _f, _r: _squeeze(tyre_matrices(p)), float(N_f), float(N_r), 0.0, grade_rad, 0.0)


def _squeeze(mx: Matrices) -> Matrices:
    return Matrices(mass_diag=np.asarray(mx.mass_diag, dtype=np.float64).reshape(3),
                    damping=np.asarray(mx.damping, dtype=np.float64).reshape(3, 3),
                    stiffness=np.asarray(mx.stiffness, dtype=np.float64).reshape(3, 3))


@dataclass(frozen=True, slots=True)
class Response:
    """The body's motion about the operating point (docs/model.md conventions: z down, theta nose up, x forward),
    sampled at the road's instants, and the tyre forces. Accelerations are the equations' own right-hand side."""

    t_s: NDArray[np.float64]
    z_m: NDArray[np.float64]
    theta_rad: NDArray[np.float64]
    z_rate_mps: NDArray[np.float64]
    theta_rate_rad_s: NDArray[np.float64]
    x_rate_mps: NDArray[np.float64]  # fore-aft velocity perturbation
    z_accel_mps2: NDArray[np.float64]
    theta_accel_rad_s2: NDArray[np.float64]
    x_accel_mps2: NDArray[np.float64]
    tyre_force_front_n: NDArray[np.float64]  # total normal force N_f0 + k delta + c delta' (>= 0 with lift-off)
    tyre_force_rear_n: NDArray[np.float64]
    road: RoadInput
    lift_off: bool
    speed_mps: float
    grade_rad: float
    accel_mps2: float

    @property
    def states(self) -> NDArray[np.float64]:
        """(N, 5) on y = (z, theta, z', theta', x')."""
        return np.column_stack([self.z_m, self.theta_rad, self.z_rate_mps, self.theta_rate_rad_s, self.x_rate_mps])

    @property
    def airborne_front(self) -> NDArray[np.bool_]:
        return self.tyre_force_front_n <= 0.0

    @property
    def airborne_rear(self) -> NDArray[np.bool_]:
        return self.tyre_force_rear_n <= 0.0


def simulate(model: TruckModel, road: RoadInput, initial_state: NDArray[np.float64] | None = None, *,
             lift_off: bool = False, rtol: float = 1e-7) -> Response:
    """The response to ``road`` from ``initial_state`` (5,: z m, theta rad, z' m/s, theta' rad/s, x' m/s;
    default: at rest at the operating point). Linear: exact FOH discretisation; ``lift_off``: solve_ivp with
    the tyre forces clipped at zero (``rtol`` its relative tolerance)."""
    t = np.asarray(road.t_s, dtype=np.float64)
    y0 = np.zeros(N_STATES) if initial_state is None else np.asarray(initial_state, dtype=np.float64).reshape(-1)
    if y0.shape != (N_STATES,) or not np.all(np.isfinite(y0)):
        raise ConfigError(f"initial state: expected {N_STATES} finite values {STATE_NAMES}")
    if t.size < 2 or not np.all(np.diff(t) > 0):
        raise ConfigError("the road's time grid must have at least two increasing samples")
    v = road.stacked()
    if lift_off:
        y = _integrate_clipped(model, t, v, y0, rtol)
    elif road.is_zero and not np.any(y0):
        y = np.zeros((t.size, N_STATES))  # at rest at the operating point: stays there exactly
    else:
        A, B = model.state_matrix, model.input_matrix
        _, _, y = scipy.signal.lsim((A, B, np.eye(N_STATES), np.zeros((N_STATES, 4))), v, t, X0=y0, interp=True)
        y = np.asarray(y).reshape(t.size, N_STATES)
    dy, f_front, f_rear = model.rates(y.T, v.T, lift_off)
    return Response(t_s=t, z_m=y[:, 0], theta_rad=y[:, 1], z_rate_mps=y[:, 2], theta_rate_rad_s=y[:, 3],
                    x_rate_mps=y[:, 4], z_accel_mps2=dy[2], theta_accel_rad_s2=dy[3], x_accel_mps2=dy[4],
                    tyre_force_front_n=f_front, tyre_force_rear_n=f_rear, road=road, lift_off=lift_off,
                    speed_mps=model.speed_mps, grade_rad=model.grade_rad, accel_mps2=model.accel_mps2)


def settled_state(model: TruckModel, road: RoadInput) -> NDArray[np.float64]:
    """The truck at rest on the road's elevation at its first sample: A y + B (u_f, u_r, 0, 0) = 0 (least squares:
    a stationary truck's fore-aft rate is free, and is 0 here). A uniform elevation U gives z = -U, theta = 0."""
    v0 = np.array([road.front_m[0], road.rear_m[0], 0.0, 0.0])
    return np.linalg.lstsq(model.state_matrix, -(model.input_matrix @ v0), rcond=None)[0]


def _integrate_clipped(model: TruckModel, t: NDArray[np.float64], v: NDArray[np.float64], y0: NDArray[np.float64],
                       rtol: float) -> NDArray[np.float64]:
    """solve_ivp on the clipped equations; the road is linear between its samples (as in the linear case)."""
    t0, dt, n = t[0], t[1] - t[0], t.size
    uniform = np.allclose(np.diff(t), dt, rtol=1e-9, atol=0.0)
    vt = np.ascontiguousarray(v.T)

    def road_at(tau: float) -> NDArray[np.float64]:
        if uniform:
            x = (tau - t0) / dt
            i = min(max(int(x), 0), n - 2)
            w = min(max(x - i, 0.0), 1.0)
            return vt[:, i] * (1.0 - w) + vt[:, i + 1] * w
        return np.array([np.interp(tau, t, row) for row in vt])

    def fun(tau: float, y: NDArray[np.float64]) -> NDArray[np.float64]:
        return model.rates(y, road_at(tau), True)[0]

    # never step over a road sample's kink (a smooth road has none)
    max_step = np.inf if not np.any(v) else float(np.min(np.diff(t)))
    sol = scipy.integrate.solve_ivp(fun, (t[0], t[-1]), y0, method="RK45", t_eval=t, rtol=rtol,
                                    atol=1e-12 + rtol * 1e-3, max_step=max_step)
    if not sol.success:
        raise ConfigError(f"the lift-off integration failed: {sol.message}")
    return sol.y.T
