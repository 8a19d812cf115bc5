"""PNG figures for the study and the replay report (matplotlib, Agg; no ROS imports)."""

from __future__ import annotations

from pathlib import Path
from typing import Any, Mapping

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

__all__ = ["sweep_histograms", "root_locus", "replay_report"]

_LABELS = {"grade_percent": "grade (%)", "speed_kmh": "speed (km/h)", "rolling_resistance": "rolling resistance",
           "h_m": "CG height h (m)", "a_m": "front axle-CG a (m)", "iyy_kg_m2": "I_yy (kg m²)",
           "tyre_stiffness_front_n_per_m": "k_tf (kN/m)", "tyre_stiffness_rear_n_per_m": "k_tr (kN/m)",
           "tyre_damping_front_n_s_per_m": "c_tf (kN s/m)", "tyre_damping_rear_n_s_per_m": "c_tr (kN s/m)"}
_SCALE = {"tyre_stiffness_front_n_per_m": 1e-3, "tyre_stiffness_rear_n_per_m": 1e-3,
          "tyre_damping_front_n_s_per_m": 1e-3, "tyre_damping_rear_n_s_per_m": 1e-3}


def sweep_histograms(scenarios: Mapping[str, Mapping[str, Any]], axes_values: Mapping[str, Mapping[str, np.ndarray]],
                     cls: int, title: str, path: str | Path) -> None:
    """One panel per parameter: share of the class's cases at each parameter value (sums to 1)."""
    names = list(next(iter(axes_values.values())).keys())
    fig, axs = plt.subplots(2, 5, figsize=(18, 7), constrained_layout=True)
    width = 0.8 / max(len(scenarios), 1)
    for k, name in enumerate(names):
        ax = axs.flat[k]
        for j, (sc_name, sc) in enumerate(scenarios.items()):
            h = np.asarray(sc["hist"][name][cls], dtype=float)
            share = h / h.sum() if h.sum() > 0 else h
            x = np.arange(len(share)) + (j - (len(scenarios) - 1) / 2) * width
            ax.bar(x, share, width=width, label=f"{sc_name} ({int(h.sum()):,})")
        vals = axes_values[next(iter(axes_values))][name] * _SCALE.get(name, 1.0)
        ax.set_xticks(np.arange(len(vals)))
        step = max(1, len(vals) // 6)
        ax.set_xticklabels([f"{v:.3g}" if i % step == 0 else "" for i, v in enumerate(vals)], fontsize=8)
        ax.set_xlabel(_LABELS.get(name, name))
        ax.set_ylim(0, 1)
        if k % 5 == 0:
            ax.set_ylabel("share of cases")
        if k == 0:
            ax.legend(fontsize=8)
    fig.suptitle(title)
    fig.savefig(path, dpi=90)
    plt.close(fig)


def root_locus(scenarios: Mapping[str, Mapping[str, Any]], zeta_sm: float, path: str | Path) -> None:
    """Least-damped eigenvalue of each sampled case (and of every unstable case), with zeta lines."""
    fig, ax = plt.subplots(figsize=(10, 7), constrained_layout=True)
    colours = {0: "tab:green", 1: "tab:orange", 2: "tab:red"}
    names = {0: "stable", 1: "potentially unstable", 2: "unstable"}
    wmax = 1.0
    for marker, (sc_name, sc) in zip(("o", "^", "s", "D"), scenarios.items()):
        for source, alpha, size in (("sample", 0.25, 4), ("unstable", 0.8, 10)):
            d = sc[source]
            if len(d["class"]) == 0:
                continue
            s = _least_damped(d["eig"])
            for c in (0, 1, 2):
                sel = (d["class"] == c) & np.isfinite(s)
                if source == "unstable" and c != 2 or not sel.any():
                    continue
                ax.scatter(s[sel].real, s[sel].imag / (2 * np.pi), s=size, alpha=alpha, marker=marker,
                           color=colours[c], label=f"{sc_name}: {names[c]}" + (" (all)" if source == "unstable" else
                                                                              " (sample)"))
                wmax = max(wmax, float(np.nanmax(s[sel].imag)))
    w = np.linspace(0, wmax * 1.05, 50)
    for z, style in ((zeta_sm, "--"), (zeta_sm / 2, ":")):
        ax.plot(-z / np.sqrt(1 - z * z) * w, w / (2 * np.pi), "k" + style, lw=1, label=f"ζ = {z:g}")
    ax.axvline(0, color="k", lw=0.8)
    ax.set_xlabel("growth rate σ (1/s)")
    ax.set_ylabel("frequency ω/2π (Hz)")
    ax.set_title("Root locus of the least-damped mode (5-state eigenvalues, upper half plane)")
    ax.legend(fontsize=8, markerscale=2)
    fig.savefig(path, dpi=90)
    plt.close(fig)


def _least_damped(eig: np.ndarray) -> np.ndarray:
    """Per row, the upper-half-plane eigenvalue with the least damping ratio (eigenvalues arrive sorted)."""
    upper = np.where(eig.imag > 0, eig, np.nan)
    mag = np.abs(upper)
    zeta = np.where(np.isfinite(mag) & (mag > 0), -upper.real / np.where(mag > 0, mag, 1), np.inf)
    k = np.argmin(zeta, axis=-1)
    return np.take_along_axis(upper, k[:, None], axis=-1)[:, 0]


def replay_report(t_s: np.ndarray, series: Mapping[str, np.ndarray], verdicts: np.ndarray, zeta_sm: float,
                  title: str, path: str | Path) -> None:
    """Margin and robust margin over speed, grade and payload; warning and unstable spans shaded."""
    fig, axs = plt.subplots(4, 1, figsize=(13, 10), sharex=True, constrained_layout=True,
                            gridspec_kw={"height_ratios": [2.2, 1, 1, 1]})
    shade = {"POTENTIALLY_UNSTABLE": ("tab:orange", 0.18), "UNSTABLE": ("tab:red", 0.3),
             "STALE": ("tab:gray", 0.25), "INFEASIBLE": ("tab:blue", 0.08)}
    for name, (colour, alpha) in shade.items():
        on = verdicts == name
        if not on.any():
            continue
        edges = np.flatnonzero(np.diff(np.concatenate([[0], on.astype(int), [0]])))
        for k, (a, b) in enumerate(zip(edges[::2], edges[1::2])):
            for ax in axs:
                ax.axvspan(t_s[a], t_s[min(b, len(t_s) - 1)], color=colour, alpha=alpha, lw=0,
                           label=name if (k == 0 and ax is axs[0]) else None)
    ax = axs[0]
    ax.plot(t_s, series["margin"], color="k", lw=1.2, label="margin ζ_min − ζ_SM")
    ax.plot(t_s, series["robust_margin"], color="tab:purple", lw=0.9, alpha=0.8, label="robust margin")
    ax.axhline(0, color="tab:orange", lw=1, ls="--")
    ax.axhline(-zeta_sm, color="tab:red", lw=1, ls="--")
    ax.set_ylabel("margin")
    ax.legend(loc="lower left", fontsize=8, ncol=4)
    for ax, key, label in ((axs[1], "speed_kmh", "speed (km/h)"), (axs[2], "grade_percent", "grade (%)"),
                           (axs[3], "payload_t", "payload (t)")):
        ax.plot(t_s, series[key], color="tab:blue", lw=1)
        ax.set_ylabel(label)
    axs[-1].set_xlabel("time (s)")
    fig.suptitle(title)
    fig.savefig(path, dpi=85)
    plt.close(fig)
