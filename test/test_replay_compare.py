"""replay --compare-config: one bag under two truck files side by side (issue 15), on the shortest shipped bag."""

from __future__ import annotations

import contextlib
import io
import json
import signal
from pathlib import Path

import numpy as np
import pytest
from matplotlib.backends.backend_agg import FigureCanvasAgg

from hop_monitor import cli
from hop_monitor.bags import COMPARE_TIMELINE_FIELDS, TIMELINE_FIELDS, compare_replays, replay, summarize
from hop_monitor.study.plots import ComparedMargin, replay_report

REPO = Path(__file__).resolve().parents[1]
BAG = REPO / "bags" / "synth" / "unstable"  # 95 s: the shortest shipped bag
WORN = REPO / "config" / "worn_tyres_truck.yaml"  # A: the bag's own truck, UNSTABLE and POTENTIALLY_UNSTABLE
REFERENCE = REPO / "config" / "reference_truck.yaml"


def run_cli(*args: str) -> int:
    """``hop-monitor`` in this process (no interpreter start-up), its SIGINT/SIGTERM handlers restored after."""
    saved = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        return cli.main([str(a) for a in args])
    finally:
        for s, handler in saved.items():
            signal.signal(s, handler)


def truck_file(path: Path, *, damping: float = 30000.0, rate_hz: float = 20.0) -> Path:
    """The reference truck with another tyre damping (N s/m per tyre) and monitor.rate_hz."""
    text = REFERENCE.read_text()
    for old, new in (('id: "reference-250t"', 'id: "damped-250t"'),
                     ("tyre_damping_front_n_s_per_m: 30000.0", f"tyre_damping_front_n_s_per_m: {damping}"),
                     ("tyre_damping_rear_n_s_per_m: 30000.0", f"tyre_damping_rear_n_s_per_m: {damping}"),
                     ("rate_hz: 20.0", f"rate_hz: {rate_hz}")):
        assert old in text
        text = text.replace(old, new)
    path.write_text(text)
    return path


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """A replay with --compare-config B (and what it printed), one without, and B's own replay (as a user would
    run it: with the observed modes)."""
    tmp = tmp_path_factory.mktemp("compare")
    damped = truck_file(tmp / "damped_truck.yaml", damping=60000.0)  # STABLE all along the bag
    printed = io.StringIO()
    with contextlib.redirect_stdout(printed):
        assert run_cli("replay", BAG, "--config", WORN, "--compare-config", damped, "--out", tmp / "cmp",
                       "--no-bag", "--no-progress") == 0
    assert run_cli("replay", BAG, "--config", WORN, "--out", tmp / "plain", "--no-bag", "--no-plot",
                   "--no-progress") == 0
    return {"cmp": tmp / "cmp", "plain": tmp / "plain", "damped": damped, "b": replay(BAG, config=damped),
            "printed": printed.getvalue()}


def test_main_outputs_are_those_of_a_replay_without_compare_config(runs):
    cmp_dir, plain = runs["cmp"], runs["plain"]
    # summary.json: the same text once its last section, compare, is taken out
    summ = json.loads((cmp_dir / "summary.json").read_text())
    assert list(summ)[-1] == "compare"
    del summ["compare"]
    assert json.dumps(summ, indent=2) == (plain / "summary.json").read_text()
    # timeline.csv: each line is the plain one's, byte for byte, and then the two compare columns
    base = (plain / "timeline.csv").read_text().splitlines()
    lines = (cmp_dir / "timeline.csv").read_text().splitlines()
    assert base[0] == ",".join(TIMELINE_FIELDS)
    assert lines[0] == ",".join(TIMELINE_FIELDS + COMPARE_TIMELINE_FIELDS)
    assert len(lines) == len(base) > 1000
    for got, want in zip(lines[1:], base[1:]):
        assert got.startswith(want + ",") and got[len(want) + 1:].count(",") == 1
    # the observed modes are the main run's
    assert (cmp_dir / "observed_modes.csv").read_bytes() == (plain / "observed_modes.csv").read_bytes()


def test_compare_section_is_the_separate_replays_summaries(runs):
    summ = json.loads((runs["cmp"] / "summary.json").read_text())
    cmp, b = summ["compare"], json.loads(json.dumps(summarize(runs["b"])))
    assert cmp["config"] == str(runs["damped"]) and cmp["main_config"] == str(WORN) and cmp["truck"] == "damped-250t"
    for key in ("time_s", "distance_m", "worst_margin", "warning_episodes", "warnings_raised"):
        assert cmp[key] == b[key], key
    assert cmp["time_s"] == {"STABLE": 95.05} and cmp["warnings_raised"] == 0 and summ["warnings_raised"] == 1
    # the cycles whose verdicts differ, counted from the two timelines (A's: the plain replay's)
    rows = (runs["plain"] / "timeline.csv").read_text().splitlines()[1:]
    verdict_a = [r.split(",")[TIMELINE_FIELDS.index("verdict")] for r in rows]
    verdict_b = [r.verdict.name for r in runs["b"].results]
    pairs: dict[tuple[str, str], int] = {}
    for va, vb in zip(verdict_a, verdict_b, strict=True):
        if va != vb:
            pairs[va, vb] = pairs.get((va, vb), 0) + 1
    assert len(pairs) == 2  # UNSTABLE and POTENTIALLY_UNSTABLE under A, STABLE under B
    assert {(d["main"], d["compare"]): d["cycles"] for d in cmp["verdict_differences"]} == pairs
    assert cmp["cycles_differing"] == sum(pairs.values()) and cmp["cycles"] == len(rows)
    assert [d["cycles"] for d in cmp["verdict_differences"]] == sorted(pairs.values(), reverse=True)
    assert all(d["time_s"] == round(d["cycles"] / 20.0, 3) for d in cmp["verdict_differences"])
    raised_a = sum(r.split(",")[TIMELINE_FIELDS.index("level")] != "OK" for r in rows)  # WARN/ERROR: the alarm
    assert cmp["warning_cycles_main_only"] == raised_a > 0 and cmp["warning_cycles_compare_only"] == 0
    # timeline: B's margin and verdict per cycle, with every digit
    extra = [line.rsplit(",", 2)[1:] for line in (runs["cmp"] / "timeline.csv").read_text().splitlines()[1:]]
    assert extra == [[repr(r.margin), r.verdict.name] for r in runs["b"].results]


def test_the_same_file_twice_differs_in_no_cycle(runs):
    b_again = replay(BAG, config=runs["damped"], overrides={"observe.enabled": False})  # as the compare run does
    c = compare_replays(runs["b"], b_again, main_config=runs["damped"], compare_config=runs["damped"])
    assert c.cycles == len(runs["b"].results) and c.cycles_differing == 0 and c.verdict_differences == ()
    assert c.warning_cycles_main_only == c.warning_cycles_compare_only == 0
    assert c.time_s == summarize(runs["b"])["time_s"]


def test_roles_swapped_swap_the_counts(runs):
    a = replay(BAG, config=WORN, overrides={"observe.enabled": False})
    ab = compare_replays(a, runs["b"], main_config=WORN, compare_config=runs["damped"])
    ba = compare_replays(runs["b"], a, main_config=runs["damped"], compare_config=WORN)
    assert ab.cycles_differing == ba.cycles_differing == len(a.results)  # STABLE all along under B, never under A
    assert {(d.main, d.compare, d.cycles) for d in ab.verdict_differences} == \
        {(d.compare, d.main, d.cycles) for d in ba.verdict_differences}
    assert ab.warning_cycles_main_only == ba.warning_cycles_compare_only > 0
    assert ab.warning_cycles_compare_only == ba.warning_cycles_main_only == 0
    assert ba.warnings_raised == summarize(a)["warnings_raised"] == 1
    # both warn (POTENTIALLY_UNSTABLE under the reference truck) in the same cycles: neither counts them
    ref = replay(BAG, config=REFERENCE, overrides={"observe.enabled": False})
    ar = compare_replays(a, ref, main_config=WORN, compare_config=REFERENCE)
    assert ar.warnings_raised == 1 and ar.warning_cycles_main_only == ar.warning_cycles_compare_only == 0
    assert [(d.main, d.compare) for d in ar.verdict_differences] == [("UNSTABLE", "POTENTIALLY_UNSTABLE")]


def test_printed_summary_has_one_line_per_file(runs):
    out = runs["printed"].splitlines()
    # absolute paths are named by their file name
    a_line = next(line for line in out if line.startswith("  worn_tyres_truck.yaml "))
    b_line = next(line for line in out if line.startswith("  damped_truck.yaml "))
    header = out[out.index(a_line) - 1]
    assert out.index(b_line) == out.index(a_line) + 1 and "STABLE" in header and "UNSTABLE" in header
    assert "worn-tyres-250t" in a_line and "damped-250t" in b_line
    assert a_line.split()[-2:] == ["1", "-0.0634"] and b_line.split()[-2] == "0"  # warnings, worst margin
    assert b_line.index(" 95.0 s") == header.index("STABLE") + len("STABLE") - len(" 95.0 s")  # under STABLE
    assert any(line.startswith("verdicts differ in 1901 of 1901 cycles: UNSTABLE under") for line in out)


@pytest.mark.parametrize("problem", ["missing", "not a params file", "invalid value", "other rate"])
def test_bad_compare_config_is_one_line_exit_2_nothing_written(tmp_path, capsys, problem):
    bad = {"missing": lambda: tmp_path / "nope.yaml",
           "not a params file": lambda: REPO / "README.md",
           "invalid value": lambda: _broken(tmp_path),
           "other rate": lambda: truck_file(tmp_path / "slow.yaml", rate_hz=10.0)}[problem]()
    capsys.readouterr()
    assert run_cli("replay", BAG, "--compare-config", bad, "--out", tmp_path / "out", "--no-progress") == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("hop-monitor replay: error: --compare-config")
    assert str(bad) in err and "Traceback" not in err
    assert not (tmp_path / "out").exists()


def _broken(tmp_path: Path) -> Path:
    path = truck_file(tmp_path / "broken.yaml")
    path.write_text(path.read_text().replace("mass_empty_kg: 153000.0", "mass_empty_kg: -1.0"))
    return path


def test_report_draws_both_margins_and_names_both_files(tmp_path, runs):
    assert (runs["cmp"] / "report.png").stat().st_size > 20_000
    t = np.arange(400) * 0.05
    margin = 0.02 * np.sin(t)
    series = {"margin": margin, "robust_margin": margin - 0.005, "speed_kmh": 30 + t, "grade_percent": -t,
              "payload_t": np.full_like(t, 227.0)}
    verdicts = np.where(margin < 0, "POTENTIALLY_UNSTABLE", "STABLE")
    compared = ComparedMargin("config/start.yaml", "calibrated.yaml", margin + 0.03)
    fig = replay_report(t, series, verdicts, 0.05, "compare", tmp_path / "r.png", compare=compared)
    FigureCanvasAgg(fig).draw()
    r = fig.canvas.get_renderer()
    ax = fig.axes[0]
    line = next(ln for ln in ax.lines if ln.get_gid() == "compare_margin")
    assert np.array_equal(line.get_ydata(), compared.margin)
    legend = ax.get_legend()
    texts = [x.get_text() for x in legend.get_texts()]
    assert "margin ζ_min − ζ_SM: calibrated.yaml" in texts and "margin ζ_min − ζ_SM: config/start.yaml" in texts
    assert "config/start.yaml" in legend.get_title().get_text()  # the shading is the main file's verdicts
    box = legend.get_window_extent(r)
    assert box.x1 <= fig.bbox.x1 and box.y0 >= ax.get_window_extent(r).y1 - 1
    assert box.y1 <= fig._suptitle.get_window_extent(r).y0 + 1
