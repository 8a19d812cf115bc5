"""The figures read well: checked on the matplotlib Figure objects the plotting functions return."""

from __future__ import annotations

import numpy as np
import pytest
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.collections import PathCollection
from matplotlib.colors import to_rgb
from matplotlib.transforms import Bbox

from hop_monitor.study.plots import _LABELS, _SCALE, _plain_tick, replay_report, root_locus, sweep_histograms

ZETA_SM = 0.05


def draw(fig):
    FigureCanvasAgg(fig).draw()
    return fig.canvas.get_renderer()


def overlap(a: Bbox, b: Bbox) -> bool:
    return a.x0 < b.x1 and b.x0 < a.x1 and a.y0 < b.y1 and b.y0 < a.y1


# ---------------------------------------------------------------- replay report
def _replay_inputs(n=2800):
    t = np.arange(n) * 0.1
    margin = 0.04 * np.cos(t / 20) - 0.02
    margin[300:600] = np.nan  # standstill: no margin
    verdicts = np.full(n, "STABLE", dtype=object)
    verdicts[margin < 0] = "POTENTIALLY_UNSTABLE"
    verdicts[300:600] = "INFEASIBLE"
    verdicts[1400:1500] = "UNSTABLE"
    verdicts[2000:2050] = "STALE"
    margin[1400:1500] = -0.07
    series = {"margin": margin, "robust_margin": margin - 0.006, "speed_kmh": 30 + 20 * np.sin(t / 30),
              "grade_percent": 10 * np.sin(t / 50), "payload_t": np.where(t > 50, 227.0, 0.0)}
    return t, series, np.asarray(verdicts, dtype=str)


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    path = tmp_path_factory.mktemp("report") / "report.png"
    t, series, verdicts = _replay_inputs()
    fig = replay_report(t, series, verdicts, ZETA_SM, "test replay", path, hysteresis=0.01)
    return fig, draw(fig), path


def test_report_is_saved(report):
    _, _, path = report
    assert path.stat().st_size > 20_000


def test_threshold_lines_are_labelled_on_the_axis(report):
    fig, r, _ = report
    ax = fig.axes[0]
    labels = [t for t in ax.texts if t.get_gid() == "threshold_label"]
    lines = [ln for ln in ax.lines if ln.get_gid() == "threshold"]
    assert len(labels) == len(lines) == 3
    texts = " | ".join(t.get_text() for t in labels)
    assert "unstable" in texts and "warning" in texts and "clears" in texts and "0.05" in texts and "0.01" in texts
    # each label sits at its line's height, just right of the axes, inside the figure (not clipped)
    fig_box, ax_box = fig.bbox, ax.get_window_extent(r)
    boxes = [t.get_window_extent(r) for t in labels]
    for text, line, box in zip(labels, lines, boxes):
        y_line = ax.transData.transform((0, line.get_ydata()[0]))[1]
        assert box.y0 - 2 <= y_line <= box.y1 + 2, text.get_text()
        assert box.x0 >= ax_box.x1 - 1 and box.x1 <= fig_box.x1 and box.y0 >= 0 and box.y1 <= fig_box.y1
    for i in range(3):
        for j in range(i + 1, 3):
            assert not overlap(boxes[i], boxes[j]), (labels[i].get_text(), labels[j].get_text())


def test_legend_is_readable_and_covers_neither_data_nor_thresholds(report):
    fig, r, _ = report
    ax = fig.axes[0]
    legend = ax.get_legend()
    assert legend is not None and min(t.get_fontsize() for t in legend.get_texts()) >= 10
    names = {t.get_text() for t in legend.get_texts()}
    assert {"potentially unstable", "unstable", "stale input", "infeasible (standstill)", "robust margin"} <= names
    lbox = legend.get_window_extent(r)
    assert lbox.y0 >= ax.get_window_extent(r).y1 - 1, "legend is outside (above) the margin panel"
    for t in ax.texts:
        assert not overlap(lbox, t.get_window_extent(r)), t.get_text()
    for line in ax.lines:
        if line.get_gid() == "threshold":
            y = ax.transData.transform((0, line.get_ydata()[0]))[1]
            assert not (lbox.y0 <= y <= lbox.y1), "legend lies on a threshold line"
    assert not overlap(lbox, fig._suptitle.get_window_extent(r))


def test_unstable_line_is_inside_the_margin_axis(report):
    fig, _, _ = report
    lo, hi = fig.axes[0].get_ylim()
    assert lo < -ZETA_SM - 0.003 and hi > 0.01


# ---------------------------------------------------------------- root locus
def _eig_rows(sigma, freq_hz):
    w = 2 * np.pi * np.asarray(freq_hz)
    s = np.asarray(sigma)
    other = np.full_like(s, -3.0)
    return np.stack([s + 1j * w, s - 1j * w, other + 20j, other - 20j, np.full_like(s, -30.0) + 0j], axis=1)


def _scenario(rng, n, unstable_sigma):
    sigma = -rng.exponential(0.8, n)
    freq = rng.uniform(0.5, 2.5, n)
    zeta = -sigma / np.hypot(sigma, 2 * np.pi * freq)
    cls = np.where(zeta < ZETA_SM, 1, 0)
    u = np.asarray(unstable_sigma)
    return {"sample": {"class": cls, "eig": _eig_rows(sigma, freq)},
            "unstable": {"class": np.full(u.size, 2), "eig": _eig_rows(u, rng.uniform(1.0, 1.6, u.size))}}


@pytest.fixture(scope="module")
def locus(tmp_path_factory):
    rng = np.random.default_rng(0)
    sc = {"empty": _scenario(rng, 3000, np.geomspace(1e-5, 0.05, 40)),
          "full": _scenario(rng, 3000, np.geomspace(1e-6, 0.14, 400))}
    path = tmp_path_factory.mktemp("locus") / "root_locus.png"
    fig = root_locus(sc, ZETA_SM, path)
    return fig, draw(fig), path


def _collections(ax):
    return {c.get_gid(): c for c in ax.collections if isinstance(c, PathCollection) and c.get_gid()}


def test_scenarios_have_their_own_colour_and_marker(locus):
    fig, _, path = locus
    assert path.stat().st_size > 20_000
    cols = _collections(fig.axes[0])
    assert {"empty/sample", "empty/unstable", "full/sample", "full/unstable"} <= set(cols)
    colour = {k: to_rgb(c.get_facecolor()[0][:3]) for k, c in cols.items()}
    assert colour["empty/sample"] == colour["empty/unstable"] and colour["full/sample"] == colour["full/unstable"]
    assert np.abs(np.subtract(colour["empty/sample"], colour["full/sample"])).sum() > 0.5
    marker = {k: c.get_paths()[0].vertices.shape for k, c in cols.items()}
    assert marker["empty/sample"] != marker["full/sample"]
    names = [t.get_text() for t in fig.axes[0].get_legend().get_texts()]
    assert any(n.startswith("empty") for n in names) and any(n.startswith("full") for n in names)


def test_unstable_cases_are_spread_out_in_the_zoom_panel(locus):
    fig, _, _ = locus
    main, zoom = fig.axes[:2]
    assert zoom.get_xscale() == "symlog"
    spread = {}
    for ax in (main, zoom):
        pts = np.asarray(_collections(ax)["full/unstable"].get_offsets())
        lo, hi = ax.get_xlim()
        assert lo < pts[:, 0].min() and pts[:, 0].max() < hi, "every unstable case is inside the panel"
        px = ax.transData.transform(pts)[:, 0]
        spread[ax] = np.percentile(px, 90) - np.percentile(px, 10)
    assert spread[main] < 15, "the overview crushes them against σ = 0 (that is why there is a zoom)"
    assert spread[zoom] > 80, f"zoomed, they spread over {spread[zoom]:.0f} px"
    # the zoom also shows the ζ_SM line (the warning wedge)
    assert any("ζ_SM" in (ln.get_label() or "") for ln in zoom.lines)


def test_root_locus_ticks_are_plain_numbers(locus):
    fig, _, _ = locus
    for ax in fig.axes:
        for lab in ax.get_xticklabels() + ax.get_yticklabels():
            assert "e+" not in lab.get_text() and "e-" not in lab.get_text() and "10^" not in lab.get_text()


# ---------------------------------------------------------------- histograms
@pytest.fixture(scope="module")
def histograms(tmp_path_factory):
    axes = {"grade_percent": np.linspace(-16, 16, 17), "speed_kmh": np.linspace(8, 56.3, 5),
            "rolling_resistance": np.linspace(0.01, 0.05, 5), "h_m": np.linspace(2.53, 5.91, 5),
            "a_m": np.linspace(2.95, 3.19, 5), "iyy_kg_m2": np.linspace(5e5, 3e6, 5),
            "tyre_stiffness_front_n_per_m": np.linspace(1e6, 6e6, 5),
            "tyre_stiffness_rear_n_per_m": np.linspace(1e6, 6e6, 5),
            "tyre_damping_front_n_s_per_m": np.linspace(5e3, 5.5e4, 5),
            "tyre_damping_rear_n_s_per_m": np.linspace(5e3, 5.5e4, 5)}
    rng = np.random.default_rng(1)
    sc = {n: {"hist": {k: rng.integers(0, 50, (4, v.size)) for k, v in axes.items()}} for n in ("empty", "full")}
    path = tmp_path_factory.mktemp("hist") / "hist.png"
    fig = sweep_histograms(sc, {n: axes for n in sc}, 2, "Unstable cases per parameter value", path)
    return fig, draw(fig), path


def test_histogram_ticks_are_engineering_numbers(histograms):
    fig, _, path = histograms
    assert path.stat().st_size > 20_000
    labels = {ax.get_xlabel(): [t.get_text() for t in ax.get_xticklabels()] for ax in fig.axes}
    for name, ticks in labels.items():
        for text in ticks:
            assert "e+" not in text and "e-" not in text, (name, text)
    assert "2,250" in labels["k_tf (kN/m)"] and "6,000" in labels["k_tr (kN/m)"]
    assert "1,125" in labels["I_yy (t m²)"] and "17.5" in labels["c_tf (kN s/m)"]


def test_histogram_scenarios_have_distinct_colours(histograms):
    fig, _, _ = histograms
    ax = fig.axes[0]
    colours = {c.get_label(): to_rgb(c.patches[0].get_facecolor()[:3]) for c in ax.containers}
    assert len(colours) == 2 and len(set(colours.values())) == 2


@pytest.mark.parametrize("value, text", [(2250.0, "2,250"), (1e6, "1,000,000"), (17.5, "17.5"), (0.01, "0.01"),
                                         (-16.0, "−16"), (0.0, "0"), (1.125e3, "1,125"), (3.0e-5, "0.00003"),
                                         (56.3, "56.3"), (-0.1, "−0.1")])
def test_plain_tick(value, text):
    assert _plain_tick(value) == text


# ------------------------------------------- histograms whose scenarios have different grid values
def _differing_axes():
    """The thesis grid's shape: grade in degrees (17 values, whose labels crowd), a_m and I_yy per
    loading, and (to exercise thinning of the coloured rows) k_tf with 9 values per scenario."""
    same = {"grade_deg": np.linspace(-9.1, 9.1, 17), "speed_mph": np.linspace(5, 35, 5),
            "rolling_resistance": np.linspace(0.01, 0.05, 5), "h_m": np.linspace(2.531, 5.905, 5),
            "tyre_stiffness_rear_n_per_m": np.linspace(1e6, 6e6, 5),
            "tyre_damping_front_n_s_per_m": np.linspace(5e3, 5.5e4, 5),
            "tyre_damping_rear_n_s_per_m": np.linspace(5e3, 5.5e4, 5)}
    empty = dict(same, a_m=np.linspace(2.95, 3.186, 5), iyy_kg_m2=np.linspace(5e5, 3e6, 5),
                 tyre_stiffness_front_n_per_m=np.linspace(1e6, 6e6, 9))
    full = dict(same, a_m=np.linspace(3.54, 4.13, 5), iyy_kg_m2=np.linspace(2e6, 8e6, 5),
                tyre_stiffness_front_n_per_m=np.linspace(2.5e6, 1.45e7, 9))
    return {"empty": empty, "full": full}


@pytest.fixture(scope="module")
def histograms_differing(tmp_path_factory):
    axes = _differing_axes()
    rng = np.random.default_rng(2)
    sc = {n: {"hist": {k: rng.integers(0, 50, (4, v.size)) for k, v in a.items()}} for n, a in axes.items()}
    path = tmp_path_factory.mktemp("hist") / "hist_differing.png"
    fig = sweep_histograms(sc, axes, 2, "Unstable cases per parameter value", path)
    return fig, draw(fig), axes


def _tick_rows(ax):
    """Every row of x tick labels under a histogram panel: its own axis and its secondary axes."""
    return [ax.get_xticklabels()] + [c.get_xticklabels() for c in ax.child_axes]


def test_every_histogram_tick_label_is_its_scenarios_grid_value(histograms_differing):
    fig, _, axes = histograms_differing
    by_label = {_LABELS.get(name, name): name for name in next(iter(axes.values()))}
    panels = [ax for ax in fig.axes if ax.get_xlabel()]
    assert len(panels) == len(by_label)
    for ax in panels:
        name = by_label[ax.get_xlabel()]
        bar_colour = {c.get_label().split(" (")[0]: to_rgb(c.patches[0].get_facecolor()) for c in ax.containers}
        described = set()
        for row in _tick_rows(ax):
            shown = [t for t in row if t.get_text()]
            assert len(shown) >= 2, (name, "a row shows at least two values")
            for t in shown:
                colour = to_rgb(t.get_color())
                # a black label describes every scenario; a coloured one the scenario with that bar colour
                who = list(axes) if colour == (0, 0, 0) else [n for n, c in bar_colour.items() if c == colour]
                assert who, (name, t.get_text(), colour)
                i = t.get_position()[0]
                assert float(i).is_integer()
                for n in who:
                    expected = _plain_tick(axes[n][name][int(i)] * _SCALE.get(name, 1.0))
                    assert t.get_text() == expected, (name, n, t.get_text(), expected)
                described |= set(who)
        assert described == set(axes), (name, "every scenario's values are labelled")
    # the defect: I_yy and a labelled with the empty scenario's values only
    iyy = next(ax for ax in panels if by_label[ax.get_xlabel()] == "iyy_kg_m2")
    texts = {t.get_text() for row in _tick_rows(iyy) for t in row}
    assert {"500", "3,000", "2,000", "8,000"} <= texts
    a = next(ax for ax in panels if by_label[ax.get_xlabel()] == "a_m")
    assert {"2.95", "3.19", "3.54", "4.13"} <= {t.get_text() for row in _tick_rows(a) for t in row}


@pytest.mark.parametrize("which", ["histograms", "histograms_differing"])
def test_histogram_tick_labels_do_not_overlap(which, request):
    fig, r = request.getfixturevalue(which)[:2]
    for ax in fig.axes:
        if not ax.get_xlabel():
            continue
        boxes = [(t.get_text(), t.get_window_extent(r)) for row in _tick_rows(ax) for t in row if t.get_text()]
        for i in range(len(boxes)):
            for j in range(i + 1, len(boxes)):
                assert not overlap(boxes[i][1], boxes[j][1]), (ax.get_xlabel(), boxes[i][0], boxes[j][0])
        xlabel = ax.xaxis.label.get_window_extent(r)
        for text, box in boxes:
            assert not overlap(xlabel, box), (ax.get_xlabel(), text)
    grade = next(ax for ax in fig.axes if ax.get_xlabel().startswith("grade"))
    shown = [t.get_text() for t in grade.get_xticklabels() if t.get_text()]
    assert len(shown) >= 5 and "0" in shown, shown  # thinned, not emptied: ends and the middle stay


def test_zoom_panel_shades_exactly_the_warning_wedge(locus):
    fig, _, _ = locus
    k = ZETA_SM / np.sqrt(1 - ZETA_SM ** 2)
    for ax in fig.axes[:2]:
        wedge = [c for c in ax.collections if c.get_gid() == "warning_wedge"]
        assert len(wedge) == 1
        path = wedge[0].get_paths()[0]
        shown = wedge[0].get_transform().transform_path(path)  # as drawn (symlog in the zoom panel)
        for f in (0.02, 0.3, 1.0, 1.5, 2.5):
            line = -k * 2 * np.pi * f  # σ of the ζ_SM line at this frequency
            inside, left = (0.95 * line, f), (max(1.3 * line, -0.98), f)
            assert path.contains_point(inside) and not path.contains_point(left), (ax.get_xscale(), f)
            assert not path.contains_point((0.005, f)), "σ > 0 is the unstable band, not the wedge"
            assert shown.contains_point(ax.transData.transform(inside))
            assert not shown.contains_point(ax.transData.transform(left)), (ax.get_xscale(), f)
