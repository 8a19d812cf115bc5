"""PNG figures for the study and the replay report (matplotlib, Agg; no ROS imports)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping

import matplotlib

matplotlib.use("Agg")
import numpy as np  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402
from matplotlib.patches import Rectangle  # noqa: E402
from matplotlib.ticker import FuncFormatter  # noqa: E402

__all__ = ["sweep_histograms", "root_locus", "replay_report", "ObservedSeries", "ComparedMargin"]

_LABELS = {"grade_percent": "grade (%)", "grade_deg": "grade (deg)", "speed_kmh": "speed (km/h)",
           "speed_mph": "speed (mph)", "rolling_resistance": "rolling resistance",
           "h_m": "CG height h (m)", "a_m": "front axle-CG a (m)", "iyy_kg_m2": "I_yy (t m²)",
           "tyre_stiffness_front_n_per_m": "k_tf (kN/m)", "tyre_stiffness_rear_n_per_m": "k_tr (kN/m)",
           "tyre_damping_front_n_s_per_m": "c_tf (kN s/m)", "tyre_damping_rear_n_s_per_m": "c_tr (kN s/m)"}
_SCALE = {"iyy_kg_m2": 1e-3, "tyre_stiffness_front_n_per_m": 1e-3, "tyre_stiffness_rear_n_per_m": 1e-3,
          "tyre_damping_front_n_s_per_m": 1e-3, "tyre_damping_rear_n_s_per_m": 1e-3}


# one colour and marker per loading scenario (the same colours as the histograms' bars)
_SCENARIO_STYLE = (("tab:blue", "o"), ("tab:orange", "^"), ("tab:green", "s"), ("tab:purple", "D"))
_ZOOM_LINTHRESH = 0.01  # 1/s: the zoom panel is linear within ±this, logarithmic beyond


def _plain_tick(v: float, _pos=None) -> str:
    """A tick label as a plain engineering number: 3 significant digits, thousands separators
    (2,250 not 2.25e+03), never an exponent; a typographic minus as matplotlib's own ticks use."""
    v = float(v)
    if v == 0:
        return "0"
    text = f"{v:,.0f}" if abs(v) >= 1000 else f"{v:.3g}" if abs(v) >= 1e-4 else f"{v:.7f}".rstrip("0")
    return text.replace("-", "−")


def sweep_histograms(scenarios: Mapping[str, Mapping[str, Any]], axes_values: Mapping[str, Mapping[str, np.ndarray]],
                     cls: int, title: str, path: str | Path) -> Figure:
    """One panel per parameter: share of the class's cases at each parameter value (sums to 1).

    ``axes_values[scenario][parameter]`` are the grid values of that scenario's bars. Tick labels in
    the panel's unit as plain numbers (kN/m: 2,250; t m²: 1,125): one black row when every scenario
    has the same values there, else one row per scenario in the scenario's bar colour (I_yy:
    500 over 2,000 for empty and full). Labels are thinned (every 2nd, 4th, ... value) where they
    would overlap; every value keeps its tick mark. Returns the Figure."""
    sc_names = list(scenarios)
    names = list(next(iter(axes_values.values())).keys())
    fig = Figure(figsize=(18, 7.5), dpi=90, layout="constrained")
    axs = fig.subplots(2, 5)
    width = 0.8 / max(len(scenarios), 1)
    panels = []  # per panel: [(axis, labels), ...], one entry per row of tick labels
    for k, name in enumerate(names):
        ax = axs.flat[k]
        for j, ((colour, _), (sc_name, sc)) in enumerate(zip(_SCENARIO_STYLE, scenarios.items())):
            h = np.asarray(sc["hist"][name][cls], dtype=float)
            share = h / h.sum() if h.sum() > 0 else h
            x = np.arange(len(share)) + (j - (len(scenarios) - 1) / 2) * width
            ax.bar(x, share, width=width, color=colour, label=f"{sc_name} ({int(h.sum()):,})")
        scale = _SCALE.get(name, 1.0)
        vals = [np.asarray(axes_values[n][name], dtype=float) * scale for n in sc_names]
        same = all(v.shape == vals[0].shape and np.allclose(v, vals[0], rtol=1e-9, atol=0) for v in vals[1:])
        colours = ["k"] if same else [c for c, _ in _SCENARIO_STYLE[:len(sc_names)]]
        rows = []
        for j, (v, colour) in enumerate(zip(vals[:1] if same else vals, colours)):
            if j == 0:
                axis = ax.xaxis
            else:  # the next scenario's row: a secondary x axis whose labels sit one line lower
                sec = ax.secondary_xaxis("bottom")
                sec.set_gid(f"{name}/{sc_names[j]}")
                sec.spines["bottom"].set_visible(False)
                below = matplotlib.rcParams["xtick.major.size"] + matplotlib.rcParams["xtick.major.pad"]
                sec.tick_params(axis="x", length=0, pad=below + j * _ROW_PT)  # no tick mark: pad = its length too
                axis = sec.xaxis
            labels = [_plain_tick(t) for t in v]
            axis.set_ticks(np.arange(len(v)), labels, fontsize=9, color=colour)
            rows.append((axis, labels))
        panels.append(rows)
        ax.set_xlabel(_LABELS.get(name, name), fontsize=10, labelpad=4 + (len(rows) - 1) * _ROW_PT)
        ax.set_ylim(0, 1)
        ax.grid(axis="y", alpha=0.3)
        if k % 5 == 0:
            ax.set_ylabel("share of cases")
        if k == 0:
            ax.legend(fontsize=9)
    fig.suptitle(title, fontsize=13)
    _thin_tick_labels(fig, panels)
    fig.savefig(path, dpi=fig.dpi)
    return fig


_ROW_PT = 12.0  # points between the rows of per-scenario tick labels (9 pt text)


def _thin_tick_labels(fig: Figure, panels: list, gap_px: float = 4.0) -> None:
    """Per panel, show every s-th tick label (same s for all its rows), s the smallest step at which no
    two shown labels of a row come closer than ``gap_px``; a step that divides n - 1 (first and last
    value shown, and the middle one of a symmetric grid) is preferred when at most twice as coarse.

    One layout pass measures the labels while all are shown. Hiding labels only shrinks the panels'
    margins, so the layout that savefig redoes can only widen the tick spacing: no re-check is needed."""
    fig.draw_without_rendering()
    for rows in panels:
        # (left, right) of each label; the secondary axes share the panel's x mapping
        extents = [[(b.x0, b.x1) for b in (t.get_window_extent() for t in axis.get_ticklabels())]
                   for axis, _ in rows]
        n = min(len(e) for e in extents)

        def fits(s: int) -> bool:
            return all(e[i + s][0] - e[i][1] >= gap_px for e in extents for i in range(0, n - s, s))

        if n < 2 or fits(1):
            continue
        best = next((s for s in range(2, n) if fits(s)), n)
        step = next((d for d in range(best, 2 * best) if d < n and (n - 1) % d == 0 and fits(d)), best)
        for axis, labels in rows:
            axis.set_ticklabels([t if i % step == 0 else "" for i, t in enumerate(labels)])


def root_locus(scenarios: Mapping[str, Mapping[str, Any]], zeta_sm: float, path: str | Path) -> Figure:
    """Least-damped eigenvalue of each sampled case (and of every unstable case), with zeta lines.

    Left: the whole plane; right: the band around σ = 0 on a symmetric-log σ axis (linear within
    ±0.01 1/s), where the unstable cases (σ > 0, growth rates of 1e-6 to ~0.1 1/s) and the warning
    wedge (0 < ζ < ζ_SM) spread out. Colour and marker tell the scenario; the shading tells the class.
    Saves to ``path``; returns the Figure."""
    fig = Figure(figsize=(15, 7.5), layout="constrained")
    ax, zoom = fig.subplots(1, 2, sharey=True, gridspec_kw={"width_ratios": [1.5, 1]})
    wmax, smax = 1.0, 0.0
    for (colour, marker), (sc_name, sc) in zip(_SCENARIO_STYLE, scenarios.items()):
        for source in ("sample", "unstable"):
            d = sc[source]
            if len(d["class"]) == 0:
                continue
            s = _least_damped(d["eig"])
            sel = np.isin(d["class"], (0, 1, 2) if source == "sample" else (2,)) & np.isfinite(s)
            if not sel.any():
                continue
            x, f = s[sel].real, s[sel].imag / (2 * np.pi)
            for a in (ax, zoom):
                if source == "sample":
                    a.scatter(x, f, s=4, alpha=0.22, marker=marker, color=colour, lw=0, rasterized=True,
                              label=f"{sc_name}: sampled cases ({int(sel.sum()):,})", gid=f"{sc_name}/sample")
                else:
                    a.scatter(x, f, s=22, alpha=0.9, marker=marker, color=colour, edgecolors="k", linewidths=0.4,
                              label=f"{sc_name}: every unstable case ({int(sel.sum()):,})", gid=f"{sc_name}/unstable")
            wmax = max(wmax, float(np.nanmax(s[sel].imag)))
            smax = max(smax, float(np.nanmax(x)))
    fmax = wmax * 1.05 / (2 * np.pi)
    # dense near f = 0 too, so that the ζ lines and the wedge's edge stay smooth on the symlog σ axis
    f = np.unique(np.concatenate([np.linspace(0, fmax, 200), np.geomspace(fmax * 1e-4, fmax, 200)]))
    xmin = min(ax.get_xlim()[0], -1.0)
    xmax = max(smax * 1.6, 2 * _ZOOM_LINTHRESH)
    for a in (ax, zoom):
        # the warning wedge: between the ζ_SM line σ = −ζ_SM/√(1−ζ_SM²)·ω and σ = 0, nothing left of it
        edge = -zeta_sm / np.sqrt(1 - zeta_sm ** 2) * 2 * np.pi * f
        a.fill_betweenx(f, edge, 0, color="gold", alpha=0.15, lw=0, label="0 < ζ < ζ_SM: potentially unstable",
                        gid="warning_wedge")
        a.axvspan(0, xmax * 10, color="tab:red", alpha=0.1, lw=0, label="σ > 0: unstable")
        for z, style in ((zeta_sm, "--"), (zeta_sm / 2, ":")):
            a.plot(-z / np.sqrt(1 - z * z) * 2 * np.pi * f, f, "k" + style, lw=1,
                   label=f"ζ = {z:g}" + (" (ζ_SM)" if z == zeta_sm else ""))
        a.axvline(0, color="k", lw=0.8)
        a.grid(alpha=0.3)
    ax.set_xlim(xmin, xmax)
    ax.set_ylim(0, fmax)
    zlo = -1.0
    zoom.set_xscale("symlog", linthresh=_ZOOM_LINTHRESH, linscale=1.0)
    zoom.set_xlim(zlo, xmax)
    zoom.xaxis.set_major_formatter(FuncFormatter(_plain_tick))
    ax.add_patch(Rectangle((zlo, 0), xmax - zlo, fmax, fill=False, ec="0.3", lw=1, ls="-.", gid="zoom_box"))
    ax.text(zlo, fmax * 0.015, f"right panel: σ > {_plain_tick(zlo)} → ", ha="right", va="bottom", fontsize=9, color="0.3")
    ax.set_xlabel("growth rate σ (1/s)")
    zoom.set_xlabel(f"growth rate σ (1/s), symmetric log (linear within ±{_ZOOM_LINTHRESH:g})")
    ax.set_ylabel("frequency ω/2π (Hz)")
    ax.set_title("all cases")
    zoom.set_title("near σ = 0: the warning wedge and the unstable cases")
    handles, labels = ax.get_legend_handles_labels()
    legend = ax.legend(handles, labels, loc="upper left", fontsize=9, markerscale=2, framealpha=0.9)
    for h in legend.legend_handles:  # the sampled points are faint on purpose; their key is not
        if h is not None and hasattr(h, "set_alpha") and not isinstance(h, Rectangle):
            h.set_alpha(1.0)
    fig.suptitle("Root locus of the least-damped mode (5-state eigenvalues, upper half plane)", fontsize=13)
    fig.savefig(path, dpi=90)
    return fig


def _least_damped(eig: np.ndarray) -> np.ndarray:
    """Per row, the upper-half-plane eigenvalue with the least damping ratio (eigenvalues arrive sorted)."""
    upper = np.where(eig.imag > 0, eig, np.nan)
    mag = np.abs(upper)
    zeta = np.where(np.isfinite(mag) & (mag > 0), -upper.real / np.where(mag > 0, mag, 1), np.inf)
    k = np.argmin(zeta, axis=-1)
    return np.take_along_axis(upper, k[:, None], axis=-1)[:, 0]


_VERDICT_SHADE = {"POTENTIALLY_UNSTABLE": ("tab:orange", 0.18, "potentially unstable"),
                  "UNSTABLE": ("tab:red", 0.3, "unstable"), "STALE": ("tab:gray", 0.25, "stale input"),
                  "INFEASIBLE": ("tab:blue", 0.08, "infeasible (standstill)")}


@dataclass(frozen=True)
class ObservedSeries:
    """The replay's observed modes for the report: one entry per update; per mode (label -> array) the observed
    frequency (Hz) and zeta with their 1 sigma, and the predicted ones; ``hop`` the updates that detected a hop."""

    t_s: np.ndarray
    frequency_hz: Mapping[str, np.ndarray]
    frequency_std_hz: Mapping[str, np.ndarray]
    zeta: Mapping[str, np.ndarray]
    zeta_std: Mapping[str, np.ndarray]
    predicted_frequency_hz: Mapping[str, np.ndarray]
    predicted_zeta: Mapping[str, np.ndarray]
    hop: np.ndarray


_MODE_COLOURS = {"bounce": "tab:blue", "pitch": "tab:red"}


@dataclass(frozen=True, slots=True)
class ComparedMargin:
    """The same replay's margin under a second params file, for the report's margin panel: ``main_label`` and
    ``label`` name the main and the compare file in the legend; ``margin`` per cycle, on the report's t_s."""

    main_label: str
    label: str
    margin: np.ndarray


def _observed_panels(axs, o: ObservedSeries) -> None:
    """zeta and frequency, observed (points with 1-sigma bars) beside predicted (lines), per mode."""
    for ax, obs, std, pred, label in ((axs[0], o.zeta, o.zeta_std, o.predicted_zeta, "ζ"),
                                      (axs[1], o.frequency_hz, o.frequency_std_hz, o.predicted_frequency_hz,
                                       "frequency (Hz)")):
        for mode, colour in _MODE_COLOURS.items():
            if mode not in obs:
                continue
            ax.plot(o.t_s, pred[mode], color=colour, lw=1.2, alpha=0.8, label=f"{mode} predicted")
            ok = np.isfinite(obs[mode])
            ax.errorbar(o.t_s[ok], obs[mode][ok], yerr=np.nan_to_num(std[mode][ok]), fmt="o", ms=3, color=colour,
                        ecolor=colour, elinewidth=0.8, alpha=0.7, label=f"{mode} observed (IMU)")
        ax.set_ylabel(label)
        ax.grid(axis="y", alpha=0.3)
    axs[0].axhline(0.0, color="tab:red", lw=1.0, ls="--")
    axs[0].legend(loc="upper left", ncol=4, fontsize=9, frameon=False)


def replay_report(t_s: np.ndarray, series: Mapping[str, np.ndarray], verdicts: np.ndarray, zeta_sm: float,
                  title: str, path: str | Path, hysteresis: float | None = None,
                  observed: ObservedSeries | None = None, compare: ComparedMargin | None = None) -> Figure:
    """Margin and robust margin over speed, grade and payload; warning and unstable spans shaded (the main
    file's verdicts). With ``compare`` the second file's margin is drawn on the same axes, and the legend
    (two rows) names each line's file.

    The three decision lines are labelled at the right edge of the margin panel: 0 (the warning
    band starts), +``hysteresis`` (a warning clears above it; default: the monitor's
    ``monitor.hysteresis`` default) and -``zeta_sm`` (unstable below: zeta_min < 0). The legend sits
    above the panels, clear of the data and of those lines. Saves to ``path``; returns the Figure."""
    if hysteresis is None:
        from ..monitor import MonitorSettings
        hysteresis = MonitorSettings.hysteresis
    n_obs = 2 if observed is not None else 0
    fig = Figure(figsize=(13, 10.5 + 4.2 * (n_obs > 0)), layout="constrained")
    axs = fig.subplots(4 + n_obs, 1, sharex=True, gridspec_kw={"height_ratios": [2.4] + [1.6] * n_obs + [1, 1, 1]})
    if observed is not None:
        _observed_panels(axs[1:3], observed)
        hop = np.asarray(observed.hop, dtype=bool)
        edges = np.flatnonzero(np.diff(np.concatenate([[0], hop.astype(int), [0]])))
        for k, (a, b) in enumerate(zip(edges[::2], edges[1::2])):
            for ax in axs:
                ax.axvspan(observed.t_s[a], observed.t_s[b - 1], facecolor="none", edgecolor="darkred", hatch="//",
                           lw=0, label="hop detected (IMU)" if (k == 0 and ax is axs[0]) else None)
    every_axis, axs = axs, np.concatenate([axs[:1], axs[1 + n_obs:]])  # axs: margin, speed, grade, payload
    for name, (colour, alpha, label) in _VERDICT_SHADE.items():
        on = verdicts == name
        if not on.any():
            continue
        edges = np.flatnonzero(np.diff(np.concatenate([[0], on.astype(int), [0]])))
        for k, (a, b) in enumerate(zip(edges[::2], edges[1::2])):
            for ax in every_axis:
                ax.axvspan(t_s[a], t_s[min(b, len(t_s) - 1)], color=colour, alpha=alpha, lw=0,
                           label=label if (k == 0 and ax is axs[0]) else None)
    ax = axs[0]
    named = (lambda text: f"{text}: {compare.main_label}") if compare is not None else (lambda text: text)
    ax.plot(t_s, series["margin"], color="k", lw=1.3, label=named("margin ζ_min − ζ_SM"))
    ax.plot(t_s, series["robust_margin"], color="tab:purple", lw=1.0, alpha=0.85, label=named("robust margin"))
    if compare is not None:
        ax.plot(t_s, compare.margin, color="tab:blue", lw=1.3, label=f"margin ζ_min − ζ_SM: {compare.label}",
                gid="compare_margin")
    lines = ((0.0, "tab:orange", "--", "0: warning below", "top"),
             (hysteresis, "tab:green", ":", f"+{hysteresis:g}: warning clears", "bottom"),
             (-zeta_sm, "tab:red", "--", f"−{zeta_sm:g} (−ζ_SM): unstable below", "center"))
    for y, colour, style, text, va in lines:
        ax.axhline(y, color=colour, lw=1.2, ls=style, gid="threshold")
        ax.text(1.005, y, text, transform=ax.get_yaxis_transform(), color=colour, fontsize=10, va=va,
                ha="left", gid="threshold_label")
    lo, hi = ax.get_ylim()
    pad = 0.08 * (hi - lo)
    ax.set_ylim(min(lo, -zeta_sm - pad), max(hi, hysteresis + pad))
    ax.set_ylabel("margin")
    ax.grid(axis="y", alpha=0.3)
    handles, labels = ax.get_legend_handles_labels()
    ncol = len(labels) if compare is None else -(-len(labels) // 2)  # two rows: the file names are long
    shading = {} if compare is None else {"title": f"shaded: the verdicts under {compare.main_label}",
                                          "title_fontsize": 11, "alignment": "left"}
    ax.legend(handles, labels, loc="lower left", bbox_to_anchor=(0.0, 1.01), ncol=ncol, fontsize=11,
              frameon=False, borderaxespad=0.0, handlelength=2.5, **shading)
    for ax, key, label in ((axs[1], "speed_kmh", "speed (km/h)"), (axs[2], "grade_percent", "grade (%)"),
                           (axs[3], "payload_t", "payload (t)")):
        ax.plot(t_s, series[key], color="tab:blue", lw=1)
        ax.set_ylabel(label)
        ax.grid(axis="y", alpha=0.3)
    axs[-1].set_xlabel("time (s)")
    fig.suptitle(title, fontsize=13)
    fig.savefig(path, dpi=85)
    return fig
