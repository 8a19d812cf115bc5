"""The sensitivity study (docs/model.md §5): chunked, resumable, multi-process or Dask.

Data flow per chunk (one grade x one speed): the core's ``operating_point``
for every (rho, h, a) combination -> the core's ``matrices`` at unit tyre
stiffness/damping (M, C, K are affine in k_f, k_r, c_f, c_r, so these bases
give every inner case exactly) -> the compiled Routh-Hurwitz classifier
(``fastclass``) over (I_yy, k_f, k_r, c_f, c_r). Eigenvalues, through the
core's ``evaluate``, only for the unstable cases and the root-locus sample.
"""

from __future__ import annotations

import hashlib
import json
import os
import time
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Callable, Iterable, Mapping

import numpy as np
import yaml
from numba import njit

from .dynamics import matrices
from .errors import ConfigError
from .fastclass import classify_one, cos_table
from .operating_point import Feasibility, grade_percent_to_rad, operating_point
from .params import default_config_path
from .stability import ModelOptions, StabilityClass, evaluate
from .truck import TruckDescription, VehicleParams, load_truck

__all__ = ["AXES", "Grid", "Scenario", "load_grid", "default_grid_path", "run_sweep", "chunk_result",
           "scenario_params", "SweepResult", "CHOICES"]

# Axis order of every case index: the chunk axes first, then the operating-point
# axes, then the inner (classifier) axes.
AXES = ("grade_percent", "speed_kmh", "rolling_resistance", "h_m", "a_m", "iyy_kg_m2",
        "tyre_stiffness_front_n_per_m", "tyre_stiffness_rear_n_per_m",
        "tyre_damping_front_n_s_per_m", "tyre_damping_rear_n_s_per_m")
UNITS = {"grade_percent": "%", "speed_kmh": "km/h", "rolling_resistance": "", "h_m": "m", "a_m": "m",
         "iyy_kg_m2": "kg m^2", "tyre_stiffness_front_n_per_m": "N/m", "tyre_stiffness_rear_n_per_m": "N/m",
         "tyre_damping_front_n_s_per_m": "N s/m", "tyre_damping_rear_n_s_per_m": "N s/m"}
CHOICES = {"grade_to_angle": "beta = atan(grade_percent / 100)",
           "power_check": "P_r0 = F_r0 r_r omega_r0 / eta, slip included (omega_r0 = V / (r_r (1 - s_r0)))"}


@dataclass(frozen=True)
class Scenario:
    name: str
    payload_t: float
    axes: dict[str, np.ndarray]  # every AXES entry, 1-D, in the grid's units

    @property
    def shape(self) -> tuple[int, ...]:
        return tuple(len(self.axes[a]) for a in AXES)

    @property
    def n_cases(self) -> int:
        return int(np.prod(self.shape))

    def chunks(self) -> list[tuple[int, int]]:
        return [(g, v) for g in range(self.shape[0]) for v in range(self.shape[1])]


@dataclass(frozen=True)
class Grid:
    zeta_sm: float
    scenarios: dict[str, Scenario]
    source: str = "reference"

    def fingerprint(self, truck: TruckDescription, options: ModelOptions) -> str:
        h = hashlib.sha256()
        h.update(repr((self.zeta_sm, truck, options)).encode())
        for name, sc in self.scenarios.items():
            h.update(name.encode() + repr(sc.payload_t).encode())
            for a in AXES:
                h.update(np.ascontiguousarray(sc.axes[a]).tobytes())
        return h.hexdigest()[:16]


def default_grid_path() -> Path:
    return default_config_path().with_name("reference_grid.yaml")


def _axis(name: str, spec: Any, where: str) -> np.ndarray:
    if isinstance(spec, Mapping):
        unknown = set(spec) - {"min", "max", "count"}
        if unknown or not {"min", "max", "count"} <= set(spec):
            raise ConfigError(f"{where}: {name} must be a number or {{min, max, count}} (got keys {sorted(spec)})")
        lo, hi, n = spec["min"], spec["max"], spec["count"]
        if not all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in (lo, hi)) or \
                not isinstance(n, int) or n < 1:
            raise ConfigError(f"{where}: {name} = {dict(spec)} needs numeric min/max and an integer count >= 1")
        if n > 1 and not hi > lo:
            raise ConfigError(f"{where}: {name} max {hi} must exceed min {lo}")
        return np.linspace(float(lo), float(hi), n) if n > 1 else np.array([float(lo)])
    if isinstance(spec, (int, float)) and not isinstance(spec, bool):
        return np.array([float(spec)])
    raise ConfigError(f"{where}: {name} = {spec!r} must be a number or {{min, max, count}}")


def load_grid(path: str | Path | None = None) -> Grid:
    """Read a grid YAML (see config/reference_grid.yaml); every parameter named and checked."""
    path = Path(path) if path is not None else default_grid_path()
    try:
        doc = yaml.safe_load(path.read_text())
    except OSError as exc:
        raise ConfigError(f"{path}: cannot read grid file: {exc.strerror or exc}") from None
    except yaml.YAMLError as exc:
        raise ConfigError(f"{path}: not valid YAML: {exc}") from None
    where = str(path)
    if not isinstance(doc, Mapping) or not isinstance(doc.get("scenarios"), Mapping) or not doc["scenarios"]:
        raise ConfigError(f"{where}: needs a 'scenarios:' mapping (e.g. empty: {{payload_t: 0}})")
    unknown = set(doc) - {"zeta_sm", "parameters", "scenarios"}
    if unknown:
        raise ConfigError(f"{where}: unknown key(s) {', '.join(sorted(unknown))}")
    zeta_sm = float(doc.get("zeta_sm", 0.05))
    if not 0 < zeta_sm < 0.5:
        raise ConfigError(f"{where}: zeta_sm = {zeta_sm} is out of range: allowed (0, 0.5)")
    common = dict(doc.get("parameters") or {})
    scenarios = {}
    for name, sc in doc["scenarios"].items():
        sc = dict(sc or {})
        if "payload_t" not in sc:
            raise ConfigError(f"{where}: scenario '{name}' needs payload_t")
        payload = float(sc.pop("payload_t"))
        merged = {**common, **sc}
        bad = set(merged) - set(AXES)
        if bad:
            raise ConfigError(f"{where}: unknown parameter(s) {', '.join(sorted(bad))} "
                              f"(known: {', '.join(AXES)}, payload_t)")
        missing = [a for a in AXES if a not in merged]
        if missing:
            raise ConfigError(f"{where}: scenario '{name}' has no value for {', '.join(missing)}")
        scenarios[str(name)] = Scenario(str(name), payload, {a: _axis(a, merged[a], f"{where} [{name}]") for a in AXES})
    return Grid(zeta_sm, scenarios, str(path))


# ---------------------------------------------------------------- the compiled loop
@njit(cache=True)
def _classify_grid(K0, Kf, Kr, C0, Cf, Cr, feasible, op_axes, m, I_axis, kf_axis, kr_axis, cf_axis, cr_axis,
                   cos_k, counts, hist, tally, unstable, n_unstable, classes):
    """Classify every (op, I, k_f, k_r, c_f, c_r) case and tally as it goes.

    counts[class]; hist[axis, value, class] over the 8 in-chunk axes (rho, h, a, I, kf, kr, cf, cr);
    tally[criterion (0 D, 1 H), criterion > 0, unstable]; unstable[:n] = local flat indices;
    classes[local flat index] = class, when ``classes`` is not empty (cross-checks).
    """
    keep = classes.shape[0] > 0
    C = np.empty(9)
    K = np.empty(9)
    nI, nkf, nkr, ncf, ncr = I_axis.shape[0], kf_axis.shape[0], kr_axis.shape[0], cf_axis.shape[0], cr_axis.shape[0]
    n_inner = nI * nkf * nkr * ncf * ncr
    for o in range(K0.shape[0]):
        ir, ih, ia = op_axes[0, o], op_axes[1, o], op_axes[2, o]
        if not feasible[o]:
            if keep:
                classes[o * n_inner:(o + 1) * n_inner] = 3
            counts[3] += n_inner
            hist[0, ir, 3] += n_inner
            hist[1, ih, 3] += n_inner
            hist[2, ia, 3] += n_inner
            for i in range(nI):
                hist[3, i, 3] += n_inner // nI
            for p in range(nkf):
                hist[4, p, 3] += n_inner // nkf
            for q in range(nkr):
                hist[5, q, 3] += n_inner // nkr
            for u in range(ncf):
                hist[6, u, 3] += n_inner // ncf
            for v in range(ncr):
                hist[7, v, 3] += n_inner // ncr
            continue
        for i in range(nI):
            I = I_axis[i]
            for p in range(nkf):
                for q in range(nkr):
                    for e in range(9):
                        K[e] = K0[o, e] + kf_axis[p] * Kf[o, e] + kr_axis[q] * Kr[o, e]
                    # undamped criteria (docs/model.md eqs. 4.3-4.4)
                    t = K[0] / m - K[4] / I
                    dpos = 1 if t * t + 4.0 * K[3] * K[1] / (m * I) > 0 else 0
                    hpos = 1 if K[1] * K[3] > 0 else 0
                    for u in range(ncf):
                        for v in range(ncr):
                            for e in range(9):
                                C[e] = C0[o, e] + cf_axis[u] * Cf[o, e] + cr_axis[v] * Cr[o, e]
                            c = classify_one(m, I, C, K, cos_k)
                            counts[c] += 1
                            hist[0, ir, c] += 1
                            hist[1, ih, c] += 1
                            hist[2, ia, c] += 1
                            hist[3, i, c] += 1
                            hist[4, p, c] += 1
                            hist[5, q, c] += 1
                            hist[6, u, c] += 1
                            hist[7, v, c] += 1
                            un = 1 if c == 2 else 0
                            tally[0, dpos, un] += 1
                            tally[1, hpos, un] += 1
                            if un or keep:
                                local = ((((o * nI + i) * nkf + p) * nkr + q) * ncf + u) * ncr + v
                                if keep:
                                    classes[local] = c
                                if un:
                                    unstable[n_unstable[0]] = local
                                    n_unstable[0] += 1


def scenario_params(truck: TruckDescription, sc: Scenario, index: tuple[np.ndarray, ...] | None = None) -> tuple[
        VehicleParams, np.ndarray, np.ndarray]:
    """VehicleParams, speed (m/s), grade (rad) for cases of a scenario (``index``: arrays per axis, or the
    full broadcast grid when None)."""
    ax = sc.axes
    if index is None:
        n = len(AXES)
        vals = {a: ax[a].reshape([-1 if k == j else 1 for k in range(n)]) for j, a in enumerate(AXES)}
    else:
        vals = {a: ax[a][index[j]] for j, a in enumerate(AXES)}
    base = truck.at_payload(sc.payload_t * 1000.0)
    a = vals["a_m"]
    vp = base.replace(
        rho=vals["rolling_resistance"], h_m=vals["h_m"], a_m=a, b_m=truck.wheelbase_m - a,
        iyy_kg_m2=vals["iyy_kg_m2"],
        k_front_n_per_m=truck.tyres_front * vals["tyre_stiffness_front_n_per_m"],
        k_rear_n_per_m=truck.tyres_rear * vals["tyre_stiffness_rear_n_per_m"],
        c_front_n_s_per_m=truck.tyres_front * vals["tyre_damping_front_n_s_per_m"],
        c_rear_n_s_per_m=truck.tyres_rear * vals["tyre_damping_rear_n_s_per_m"])
    return vp, vals["speed_kmh"] / 3.6, grade_percent_to_rad(vals["grade_percent"])


def _flat9(x: np.ndarray) -> np.ndarray:
    return np.ascontiguousarray(x.reshape(-1, 9))


def chunk_result(truck: TruckDescription, sc: Scenario, chunk: tuple[int, int], options: ModelOptions,
                 keep_classes: bool = False) -> dict[str, Any]:
    """Classify every case with grade index chunk[0] and speed index chunk[1]; small summary arrays
    (plus every case's class in chunk order when ``keep_classes``)."""
    gi, vi = chunk
    ax = sc.axes
    shape = sc.shape
    base = truck.at_payload(sc.payload_t * 1000.0)
    # operating points over (rho, h, a): the core, vectorised
    R, H, A = np.meshgrid(ax["rolling_resistance"], ax["h_m"], ax["a_m"], indexing="ij")
    R, H, A = R.ravel(), H.ravel(), A.ravel()
    zero = dict(k_front_n_per_m=0.0, k_rear_n_per_m=0.0, c_front_n_s_per_m=0.0, c_rear_n_s_per_m=0.0)
    vp = base.replace(rho=R, h_m=H, a_m=A, b_m=truck.wheelbase_m - A, **zero)
    V = ax["speed_kmh"][vi] / 3.6
    beta = float(grade_percent_to_rad(ax["grade_percent"][gi]))
    with np.errstate(all="ignore"):
        op = operating_point(vp, V, beta, 0.0, power_includes_slip=options.power_includes_slip)
    flags = op.flags
    blocking = flags if options.power_limit_infeasible else flags & np.uint8(~Feasibility.POWER_LIMIT & 0xFF)
    feasible = blocking == 0
    # bases: M, C, K are affine in (k_f, k_r, c_f, c_r); the unit parts have loads (and so G) zeroed
    no_load = replace(op, load_front_n=np.zeros_like(op.load_front_n), load_rear_n=np.zeros_like(op.load_rear_n))
    fp = options.full_pitch
    with np.errstate(all="ignore"):
        m0 = matrices(vp, op, full_pitch=fp)
        unit = lambda **kw: matrices(vp.replace(**{**zero, **kw}), no_load, full_pitch=fp)  # noqa: E731
        mkf, mkr = unit(k_front_n_per_m=1.0), unit(k_rear_n_per_m=1.0)
        mcf, mcr = unit(c_front_n_s_per_m=1.0), unit(c_rear_n_s_per_m=1.0)
    clean = lambda x: np.where(feasible[:, None], _flat9(x), 0.0)  # noqa: E731
    n_chunk = int(np.prod(shape[2:]))
    counts = np.zeros(4, dtype=np.int64)
    width = max(shape[2:])
    hist = np.zeros((8, width, 4), dtype=np.int64)
    tally = np.zeros((2, 2, 2), dtype=np.int64)
    unstable = np.empty(n_chunk, dtype=np.int64)
    n_unstable = np.zeros(1, dtype=np.int64)
    op_axes = np.stack(np.unravel_index(np.arange(len(R)), shape[2:5])).astype(np.int64)
    classes = np.empty(n_chunk if keep_classes else 0, dtype=np.int8)
    _classify_grid(clean(m0.stiffness), clean(mkf.stiffness), clean(mkr.stiffness), clean(m0.damping),
                   clean(mcf.damping), clean(mcr.damping), feasible, op_axes, float(base.mass_kg),
                   ax["iyy_kg_m2"], truck.tyres_front * ax["tyre_stiffness_front_n_per_m"],
                   truck.tyres_rear * ax["tyre_stiffness_rear_n_per_m"],
                   truck.tyres_front * ax["tyre_damping_front_n_s_per_m"],
                   truck.tyres_rear * ax["tyre_damping_rear_n_s_per_m"], cos_table(options.zeta_sm),
                   counts, hist, tally, unstable, n_unstable, classes)
    n_inner = int(np.prod(shape[5:]))
    fl = flags.reshape(shape[2:5])
    flag_counts = {f.name: int(np.count_nonzero(fl & f)) * n_inner
                   for f in (Feasibility.FRONT_WHEEL_LIFT, Feasibility.REAR_WHEEL_LIFT, Feasibility.TRACTION_LIMIT,
                             Feasibility.POWER_LIMIT, Feasibility.INVALID_INPUT, Feasibility.BELOW_MIN_SPEED)}
    hist_out = {name: hist[k, :shape[2 + k], :].T.copy() for k, name in enumerate(AXES[2:])}
    tally_out = {f"{crit}_{'pos' if sgn else 'neg'}_{'unstable' if un else 'not_unstable'}": int(tally[ci, sgn, un])
                 for ci, crit in enumerate(("D", "H")) for sgn in (0, 1) for un in (0, 1)}
    base_index = np.ravel_multi_index((gi, vi) + (0,) * (len(AXES) - 2), shape)
    return {"chunk": chunk, "counts": counts, "flag_counts": flag_counts, "hist": hist_out, "tally": tally_out,
            "unstable_index": base_index + np.sort(unstable[:n_unstable[0]]), "n_cases": n_chunk,
            **({"classes": classes} if keep_classes else {})}


# ---------------------------------------------------------------- running and saving
def _chunk_path(root: Path, scenario: str, chunk: tuple[int, int]) -> Path:
    return root / "chunks" / f"{scenario}_g{chunk[0]:03d}_v{chunk[1]:03d}.json"


def _save_chunk(path: Path, res: dict[str, Any]) -> None:
    tmp = path.with_suffix(".tmp")
    doc = {"chunk": list(res["chunk"]), "counts": res["counts"].tolist(), "flag_counts": res["flag_counts"],
           "hist": {k: v.tolist() for k, v in res["hist"].items()}, "tally": res["tally"],
           "unstable_index": res["unstable_index"].tolist(), "n_cases": res["n_cases"]}
    tmp.write_text(json.dumps(doc))
    os.replace(tmp, path)  # atomic: an interrupted write never leaves a half chunk


def _load_chunk(path: Path) -> dict[str, Any]:
    doc = json.loads(path.read_text())
    return {"chunk": tuple(doc["chunk"]), "counts": np.array(doc["counts"], dtype=np.int64),
            "flag_counts": doc["flag_counts"], "hist": {k: np.array(v) for k, v in doc["hist"].items()},
            "tally": doc["tally"], "unstable_index": np.array(doc["unstable_index"], dtype=np.int64),
            "n_cases": doc["n_cases"]}


_WORKER_STATE: dict[str, Any] = {}


def _worker_run(task: tuple[str, tuple[int, int]]) -> dict[str, Any]:
    st = _WORKER_STATE
    return chunk_result(st["truck"], st["grid"].scenarios[task[0]], task[1], st["options"])


def _dask_run(truck, grid, options, task):
    return chunk_result(truck, grid.scenarios[task[0]], task[1], options)


@dataclass
class SweepResult:
    grid: Grid
    options: ModelOptions
    scenarios: dict[str, dict[str, Any]] = field(default_factory=dict)
    wall_s: float = 0.0
    workers: int = 1
    recomputed_chunks: int = 0
    reused_chunks: int = 0


def _warm_kernel() -> None:
    """Compile (or load from cache) the kernel once, before any worker forks."""
    t = load_truck()[0]
    tiny = Scenario("warm", 0.0, {a: np.array([v]) for a, v in zip(AXES, (0.0, 30.0, 0.03, 3.0, 3.0, 2e6, 3e6, 3e6, 3e4, 3e4))})
    chunk_result(t, tiny, (0, 0), ModelOptions())


def run_sweep(grid: Grid, out_dir: str | Path, *, truck: TruckDescription | None = None,
              options: ModelOptions | None = None, scenarios: Iterable[str] | None = None, workers: int | None = None,
              resume: bool = False, scheduler: str | None = None, progress: bool = True,
              eigen_sample: int = 20000) -> SweepResult:
    """Run the study into ``out_dir``; see ``report`` for the files written."""
    truck = truck or load_truck()[0]
    options = options or ModelOptions(zeta_sm=grid.zeta_sm)
    names = list(scenarios) if scenarios else list(grid.scenarios)
    for n in names:
        if n not in grid.scenarios:
            raise ConfigError(f"unknown scenario '{n}' (grid has: {', '.join(grid.scenarios)})")
    out = Path(out_dir)
    (out / "chunks").mkdir(parents=True, exist_ok=True)
    manifest = out / "chunks" / "manifest.json"
    fp = grid.fingerprint(truck, options)
    if manifest.exists():
        old = json.loads(manifest.read_text()).get("fingerprint")
        if resume and old != fp:
            raise ConfigError(f"{out}: --resume with a different grid, truck or options than the chunks on disk "
                              f"(fingerprint {old} != {fp}); use a new --out or drop --resume")
        if not resume:
            for p in (out / "chunks").glob("*.json"):
                p.unlink()
    manifest.write_text(json.dumps({"fingerprint": fp, "grid": grid.source}))
    tasks = [(n, c) for n in names for c in grid.scenarios[n].chunks()]
    done: dict[tuple[str, tuple[int, int]], dict[str, Any]] = {}
    todo = []
    for t in tasks:
        p = _chunk_path(out, *t)
        if resume and p.exists():
            done[t] = _load_chunk(p)
        else:
            todo.append(t)
    n_workers = workers or os.cpu_count() or 1
    total_cases = sum(grid.scenarios[n].n_cases for n in names)
    res = SweepResult(grid, options, workers=n_workers, reused_chunks=len(done), recomputed_chunks=len(todo))
    t0 = time.perf_counter()
    bar = _progress(total_cases, progress, initial=sum(d["n_cases"] for d in done.values()))

    def finish(task, r):
        _save_chunk(_chunk_path(out, *task), r)
        done[task] = r
        bar(r["n_cases"])

    if todo:
        if scheduler:
            _run_dask(scheduler, truck, grid, options, todo, finish)
        elif n_workers == 1:
            for t in todo:
                finish(t, chunk_result(truck, grid.scenarios[t[0]], t[1], options))
        else:
            _warm_kernel()
            import multiprocessing as mp
            _WORKER_STATE.update(truck=truck, grid=grid, options=options)
            ctx = mp.get_context("fork")
            with ctx.Pool(n_workers) as pool:
                for t, r in zip(todo, pool.imap(_worker_run, todo, chunksize=1)):
                    finish(t, r)
    bar(None)
    res.wall_s = time.perf_counter() - t0
    for n in names:
        res.scenarios[n] = _aggregate(truck, grid.scenarios[n], [done[t] for t in tasks if t[0] == n], options,
                                      eigen_sample)
    return res


def _run_dask(address: str, truck, grid, options, todo, finish: Callable) -> None:
    try:
        from distributed import Client, as_completed
    except ImportError:
        raise ConfigError("--scheduler needs the optional dependency 'distributed' (pip install dask[distributed])") from None
    with Client(address, timeout="20s") as client:
        futs = {client.submit(_dask_run, truck, grid, options, t, pure=False): t for t in todo}
        for fut in as_completed(futs):
            finish(futs[fut], fut.result())


def _progress(total: int, enabled: bool, initial: int = 0) -> Callable[[int | None], None]:
    if not enabled:
        return lambda n: None
    from tqdm import tqdm
    bar = tqdm(total=total, initial=initial, unit="case", unit_scale=True, desc="sweep", smoothing=0.1)

    def step(n: int | None) -> None:
        if n is None:
            bar.close()
        else:
            bar.update(n)
    return step


def _aggregate(truck, sc: Scenario, chunks: list[dict[str, Any]], options: ModelOptions, eigen_sample: int) -> dict[str, Any]:
    counts = sum(c["counts"] for c in chunks)
    flags: dict[str, int] = {}
    tally: dict[str, int] = {}
    for c in chunks:
        for k, v in c["flag_counts"].items():
            flags[k] = flags.get(k, 0) + v
        for k, v in c["tally"].items():
            tally[k] = tally.get(k, 0) + v
    # histograms: chunk axes from the chunk index, the rest summed over chunks
    hist = {a: np.zeros((4, len(sc.axes[a])), dtype=np.int64) for a in AXES}
    for c in chunks:
        gi, vi = c["chunk"]
        tot = c["counts"]
        hist["grade_percent"][:, gi] += tot
        hist["speed_kmh"][:, vi] += tot
        for k, v in c["hist"].items():
            hist[k] += v
    unstable = np.sort(np.concatenate([c["unstable_index"] for c in chunks])) if chunks else np.zeros(0, np.int64)
    eig = _eigen_details(truck, sc, unstable, options)
    sample = _root_locus_sample(truck, sc, options, eigen_sample)
    return {"counts": counts, "flags": flags, "tally": tally, "hist": hist, "unstable_index": unstable,
            "unstable": eig, "sample": sample, "n_cases": sc.n_cases}


def _eigen_details(truck, sc: Scenario, flat: np.ndarray, options: ModelOptions, batch: int = 200_000) -> dict[str, Any]:
    """Eigenvalues (the core's ``evaluate``) for the given cases."""
    parts = []
    for s in range(0, len(flat), batch):
        idx = np.unravel_index(flat[s:s + batch], sc.shape)
        vp, V, beta = scenario_params(truck, sc, idx)
        v = evaluate(vp, V, beta, 0.0, options)
        parts.append({"class": v.stability_class, "eig": v.eigenvalues, "zeta_min": v.zeta_min,
                      "freq": v.frequency_hz, "growth": v.growth_rate_per_s, "D": v.D, "H": v.H_hat,
                      "index": np.stack(idx, axis=-1)})
    if not parts:
        return {"class": np.zeros(0, np.int8), "eig": np.zeros((0, 5), complex), "zeta_min": np.zeros(0),
                "freq": np.zeros(0), "growth": np.zeros(0), "D": np.zeros(0), "H": np.zeros(0),
                "index": np.zeros((0, len(AXES)), np.int64)}
    return {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}


def _root_locus_sample(truck, sc: Scenario, options: ModelOptions, n: int) -> dict[str, Any]:
    rng = np.random.default_rng(12345)  # deterministic sample
    flat = np.unique(rng.integers(0, sc.n_cases, size=min(n, sc.n_cases)))
    return _eigen_details(truck, sc, flat, options)


# ---------------------------------------------------------------- report
def summary(res: SweepResult) -> dict[str, Any]:
    """The publication's tables for every scenario, JSON-ready."""
    out: dict[str, Any] = {"zeta_sm": res.options.zeta_sm, "choices": CHOICES, "grid": res.grid.source,
                           "wall_s": round(res.wall_s, 3), "workers": res.workers,
                           "chunks_recomputed": res.recomputed_chunks, "chunks_reused": res.reused_chunks,
                           "scenarios": {}}
    for name, sc in res.scenarios.items():
        c, f, t = sc["counts"], sc["flags"], sc["tally"]
        n_unst = int(c[2])
        u = sc["unstable"]
        grow = u["eig"].real > 0
        osc = grow & (np.abs(u["eig"].imag) > 0)
        freqs = np.abs(u["eig"].imag[osc]) / (2 * np.pi)
        rates = u["eig"].real[grow]
        eig_cls = np.bincount(u["class"], minlength=4)
        out["scenarios"][name] = {
            "table": {"possible cases": sc["n_cases"], "margin used": res.options.zeta_sm, "stable": int(c[0]),
                      "power limit": f["POWER_LIMIT"], "traction limit": f["TRACTION_LIMIT"],
                      "front wheel lift": f["FRONT_WHEEL_LIFT"], "rear wheel lift": f["REAR_WHEEL_LIFT"],
                      "potentially unstable": int(c[1]), "unstable": n_unst, "infeasible (any)": int(c[3])},
            "criteria_over_unstable": {
                "unstable cases": n_unst,
                "D <= 0 (undamped flutter predicted)": t["D_neg_unstable"],
                "D > 0 (criterion misses it)": t["D_pos_unstable"],
                "H_hat <= 0 (not proven stable)": t["H_neg_unstable"],
                "H_hat > 0 (criterion wrongly says stable)": t["H_pos_unstable"],
                "D agreement %": round(100 * t["D_neg_unstable"] / n_unst, 2) if n_unst else None,
                "H_hat agreement %": round(100 * t["H_neg_unstable"] / n_unst, 2) if n_unst else None},
            "criteria_over_feasible": {k: v for k, v in t.items()},
            "unstable_modes": {
                "frequency_hz": [float(freqs.min()), float(freqs.max())] if freqs.size else None,
                "frequency_hz_median": float(np.median(freqs)) if freqs.size else None,
                "growth_rate_per_s": [float(rates.min()), float(rates.max())] if rates.size else None,
                "eigen_route_agrees_on_unstable": int(eig_cls[2]), "eigen_route_differs": int(n_unst - eig_cls[2])},
        }
    return out


def format_table(summ: dict[str, Any]) -> str:
    names = list(summ["scenarios"])
    rows = list(next(iter(summ["scenarios"].values()))["table"])
    w = max(len(r) for r in rows) + 2
    lines = [f"{'':{w}}" + "".join(f"{n:>16}" for n in names)]
    for r in rows:
        cells = []
        for n in names:
            v = summ["scenarios"][n]["table"][r]
            cells.append(f"{v:>16g}" if isinstance(v, float) else f"{v:>16,}")
        lines.append(f"{r:{w}}" + "".join(cells))
    lines.append("")
    lines.append("Criteria over the unstable cases (agreement with the eigenvalue verdict)")
    for key in ("D <= 0 (undamped flutter predicted)", "H_hat <= 0 (not proven stable)", "D agreement %",
                "H_hat agreement %"):
        lines.append(f"  {key:{w + 8}}" + "".join(f"{str(summ['scenarios'][n]['criteria_over_unstable'][key]):>16}"
                                                  for n in names))
    lines.append("")
    lines.append("Unstable modes")
    for n in names:
        um = summ["scenarios"][n]["unstable_modes"]
        if um["frequency_hz"]:
            lines.append(f"  {n}: {um['frequency_hz'][0]:.2f}-{um['frequency_hz'][1]:.2f} Hz (median "
                         f"{um['frequency_hz_median']:.2f}), growth {um['growth_rate_per_s'][0]:.4f}-"
                         f"{um['growth_rate_per_s'][1]:.4f} 1/s")
        else:
            lines.append(f"  {n}: none")
    lines.append("")
    lines.append("Choices: " + "; ".join(f"{k}: {v}" for k, v in summ["choices"].items()))
    lines.append(f"Wall time {summ['wall_s']:.2f} s on {summ['workers']} worker(s)")
    return "\n".join(lines)


def write_report(res: SweepResult, out_dir: str | Path) -> dict[str, Any]:
    """counts.json, table.txt, unstable_cases.csv, histogram and root-locus PNGs in ``out_dir``."""
    from . import plots

    out = Path(out_dir)
    summ = summary(res)
    (out / "counts.json").write_text(json.dumps(summ, indent=2))
    (out / "table.txt").write_text(format_table(summ) + "\n")
    _write_unstable_csv(res, out / "unstable_cases.csv")
    axes_values = {n: res.grid.scenarios[n].axes for n in res.scenarios}
    plots.sweep_histograms(res.scenarios, axes_values, 2, "Unstable cases per parameter value",
                           out / "histograms_unstable.png")
    plots.sweep_histograms(res.scenarios, axes_values, 1, "Potentially unstable cases per parameter value",
                           out / "histograms_potentially_unstable.png")
    plots.root_locus(res.scenarios, res.options.zeta_sm, out / "root_locus.png")
    return summ


def _write_unstable_csv(res: SweepResult, path: Path) -> None:
    cols = ["scenario", "case_index"] + [f"{a}" for a in AXES] + [
        "class_eigen", "zeta_min", "frequency_hz", "growth_rate_per_s", "D", "H_hat"] + [
        f"eig{k}_{p}" for k in range(1, 6) for p in ("re", "im")]
    with path.open("w") as fh:
        fh.write(",".join(cols) + "\n")
        for name, sc in res.scenarios.items():
            u = sc["unstable"]
            axes = res.grid.scenarios[name].axes
            for k in range(len(u["class"])):
                idx = u["index"][k]
                vals = [name, str(int(sc["unstable_index"][k]))]
                vals += [repr(float(axes[a][idx[j]])) for j, a in enumerate(AXES)]
                vals += [StabilityClass(int(u["class"][k])).name] + [repr(float(u[x][k])) for x in
                                                                     ("zeta_min", "freq", "growth", "D", "H")]
                vals += [repr(float(getattr(e, p))) for e in u["eig"][k] for p in ("real", "imag")]
                fh.write(",".join(vals) + "\n")


# ---------------------------------------------------------------- fast path vs eigenvalues
def cross_check(grid: Grid, n_cases: int, *, truck: TruckDescription | None = None,
                options: ModelOptions | None = None, tol: float = 1e-6, seed: int = 0,
                progress: bool = False) -> dict[str, Any]:
    """Classify whole chunks both ways (grid kernel vs the core's eigenvalues) until ``n_cases``.

    A disagreement is "near a boundary" when the eigen route's largest growth rate
    is within ``tol`` |s| of 0 (unstable vs not) or its zeta_min within ``tol`` of
    zeta_SM (potentially unstable vs stable).
    """
    truck = truck or load_truck()[0]
    options = options or ModelOptions(zeta_sm=grid.zeta_sm)
    rng = np.random.default_rng(seed)
    tasks = [(n, c) for n, sc in grid.scenarios.items() for c in sc.chunks()]
    order = rng.permutation(len(tasks))
    checked = agree = near = far = 0
    far_examples = []
    for k in order:
        if checked >= n_cases:
            break
        name, chunk = tasks[k]
        sc = grid.scenarios[name]
        fast = chunk_result(truck, sc, chunk, options, keep_classes=True)["classes"]
        flat = np.ravel_multi_index((chunk[0], chunk[1]) + (0,) * (len(AXES) - 2), sc.shape) + np.arange(fast.size)
        idx = np.unravel_index(flat, sc.shape)
        vp, V, beta = scenario_params(truck, sc, idx)
        v = evaluate(vp, V, beta, 0.0, options)
        slow = v.stability_class
        diff = np.flatnonzero(fast != slow)
        checked += fast.size
        agree += fast.size - diff.size
        if diff.size:
            e = v.eigenvalues[diff]
            mag = np.abs(e)
            grow = np.nanmax(np.where(mag > 0, e.real / np.where(mag > 0, mag, 1), -np.inf), axis=-1)
            zmin = v.zeta_min[diff]
            is_near = (np.abs(grow) < tol) | (np.abs(zmin - options.zeta_sm) < tol)
            near += int(is_near.sum())
            far += int((~is_near).sum())
            far_examples += [(name, int(flat[i]), int(fast[i]), int(slow[i])) for i in diff[~is_near][:5]]
        if progress:
            print(f"cross-check: {checked:,} cases, {checked - agree} differ", flush=True)
    return {"cases": checked, "agree": agree, "differ_near_boundary": near, "differ_far": far,
            "tolerance": tol, "far_examples": far_examples[:20]}
