"""The segregation bound: perfect segregation's maximum flow from single-class fundamental
diagrams, known by hand on triangular diagrams; `single_class_fd` on a hand-built lake whose
rings are uniform (Edie's density and flow known by construction); the summary's rows in text,
markdown and JSON, with a number where the run has single-class rings and "not measured"
where it has none."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import polars as pl
import pytest
from conftest import run_cli
from test_headline import _lake
from test_queries_handbuilt import RING_M, RUN, HandLake, veh

from lake.catalog import build_catalog
from queries.game.compare import (
    NO_RINGS,
    flow_bins,
    segregated_max_flow,
    segregation_bounds,
    single_class_diagram,
)
from queries.install import install
from queries.relations import fetch
from queries.units import METRES_PER_MILE, SECONDS_PER_HOUR

TOL = 1e-9  # [veh/h/lane], [veh/mile/lane]: the maxima are exact up to rounding
# triangular diagrams (density [veh/mile/lane], flow [veh/h/lane]): free speed 50 (flow/density)
# for both classes, capacity 1500 at 30 (HV) and 2500 at 50 (AV), jam at 150
HV = ([0.0, 30.0, 150.0], [0.0, 1500.0, 0.0])
AV = ([0.0, 50.0, 150.0], [0.0, 2500.0, 0.0])
BOUND_ROW = (
    "segregation bound 50% AV: perfect segregation − no control, from the single-class rings "
    "(model of the lanes: interpolated)"
)
FRACTION_ROW = (
    "share of the paper's gain this ring allows at all, 50% AV: segregation bound / paper's gain"
)


def test_the_segregated_optimum_of_triangular_diagrams() -> None:
    """At 50 % AVs on 3 lanes: with 1 AV lane the AVs run at 1.5·k, the HVs at 0.75·k, and the
    flow (q_AV(1.5k) + 2·q_HV(0.75k))/3 peaks where the HVs reach capacity, k = 40: (2250 +
    2·1500)/3 = 1750. With 2 AV lanes (AVs at 0.75·k, HVs at 1.5·k) it rises as 625 + 18.75·k
    until the AVs reach capacity, k = 200/3: (2·2500 + 625)/3 = 1875, the maximum."""
    s = segregated_max_flow(0.5, 3, AV, HV)
    assert s is not None
    assert s.lanes_av == 2
    assert s.flow_vph_lane == pytest.approx(1875.0, abs=TOL)
    assert s.density_vpm == pytest.approx(200.0 / 3.0, abs=TOL)
    assert (s.av_density_vpm, s.hv_density_vpm) == (
        pytest.approx(50.0, abs=TOL),
        pytest.approx(100.0, abs=TOL),
    )
    assert (s.av_flow_vph_lane, s.hv_flow_vph_lane) == (
        pytest.approx(2500.0, abs=TOL),
        pytest.approx(625.0, abs=TOL),
    )
    assert s.edge == ()  # inside both measured ranges
    # 25 % AVs: 1 AV lane (AVs at 0.75·k, HVs at 1.125·k) peaks at k = 200/3, the AVs at
    # capacity and the HVs at 75 (937.5): (2500 + 2·937.5)/3; 2 AV lanes reach only 2500/3
    quarter = segregated_max_flow(0.25, 3, AV, HV)
    assert quarter is not None and quarter.lanes_av == 1
    assert quarter.flow_vph_lane == pytest.approx(4375.0 / 3.0, abs=TOL)
    assert quarter.hv_density_vpm == pytest.approx(75.0, abs=TOL)


def test_the_diagram_is_never_extrapolated_and_an_edge_maximum_is_named() -> None:
    # the AVs measured up to their capacity only: the same maximum, now at the AVs' last point
    s = segregated_max_flow(0.5, 3, ([0.0, 50.0], [0.0, 2500.0]), HV)
    assert s is not None and s.flow_vph_lane == pytest.approx(1875.0, abs=TOL)
    assert s.edge == ("AV",)
    # measured only up to 20 veh/mile/lane: the flow stops where the data stop, it does not go
    # on rising along the free-flow line (50·k) beyond them
    low = ([0.0, 20.0], [0.0, 1000.0])
    s = segregated_max_flow(0.5, 3, low, low)
    assert s is not None and s.flow_vph_lane == pytest.approx(50.0 * 20.0 / 1.5, abs=TOL)
    assert (s.lanes_av, s.edge) == (1, ("AV",))  # two AV lanes tie: the first split is kept
    with pytest.raises(ValueError, match="must be in"):
        segregated_max_flow(1.0, 3, AV, HV)
    assert segregated_max_flow(0.5, 3, ([0.0], [0.0]), HV) is None  # no measured AV point


def test_single_class_diagram_is_the_origin_and_max_flows_bins() -> None:
    # 12 cells at 9.8 and 10.2 (bin 10), 3 at 20 (too few for a bin of 10 cells)
    k = [9.8] * 6 + [10.2] * 6 + [20.0] * 3
    q = [400.0] * 6 + [600.0] * 6 + [900.0] * 3
    bins = flow_bins(k, q, 10)
    assert bins["bin_vpm"].to_list() == [10] and bins["cells"].to_list() == [12]
    density, flow = single_class_diagram(k, q, 10)
    np.testing.assert_allclose(density, [0.0, 10.0], atol=TOL)
    np.testing.assert_allclose(flow, [0.0, 500.0], atol=TOL)


def _rings(cls: str, density: list[float], flow: list[float]) -> pl.DataFrame:
    return pl.DataFrame({"cls": cls, "density_vpm_lane": density, "flow_vph_lane": flow})


def test_the_bound_is_segregation_less_the_no_control_max_flow_of_max_flows_bins() -> None:
    """Triangular diagrams sampled 10 cells a point, and no-control cells at 50 % AVs whose
    binned maximum is 1700 (a lone cell of 3000 is too few for a bin): 1875 − 1700 = 175."""
    kh, qh = HV
    ka, qa = AV
    rings = pl.concat(
        [_rings("HV", kh[1:] * 10, qh[1:] * 10), _rings("AV", ka[1:] * 10, qa[1:] * 10)]
    )
    cells = pl.DataFrame(
        {
            "phase": ["baseline"] * 21 + ["eval"] * 10,
            "av_percent": [50] * 31,
            "rho_vpm": [40.0] * 10 + [60.0] * 10 + [50.0] + [40.0] * 10,
            "q_vph_lane": [1600.0] * 10 + [1700.0] * 10 + [3000.0] + [2500.0] * 10,
        }
    )
    got = segregation_bounds(rings, cells, [50], lanes=3, min_cells=10).bounds.row(0, named=True)
    assert got["segregated_max_vph_lane"] == pytest.approx(1875.0, abs=TOL)
    assert got["baseline_max_vph_lane"] == pytest.approx(1700.0, abs=TOL)
    assert got["bound_vph_lane"] == pytest.approx(175.0, abs=TOL)
    assert (got["lanes_av"], got["at_edge"], got["not_measured"]) == (2, None, None)
    # no rings, one class only, no no-control bin: never a number
    none = segregation_bounds(rings.head(0), cells, [50], 3).bounds.row(0, named=True)
    assert none["bound_vph_lane"] is None and none["not_measured"] == NO_RINGS
    hv_only = rings.filter(pl.col("cls") == "HV")
    one = segregation_bounds(hv_only, cells, [50], 3).bounds.row(0, named=True)
    assert one["bound_vph_lane"] is None and "no AV single-class ring" in one["not_measured"]
    sparse = segregation_bounds(rings, cells.tail(11), [50], 3).bounds.row(0, named=True)
    assert sparse["bound_vph_lane"] is None
    assert sparse["segregated_max_vph_lane"] == pytest.approx(1875.0, abs=TOL)
    assert sparse["not_measured"].startswith("not measured: no no-control maximum flow at 50% AV")


# ---------------------------------------------------------------------------------------------
# On a hand-built lake: uniform rings, every lane filled at one spacing and one speed

SPEED_MPS = 20.0
HV_SPACING_M, AV_SPACING_M, MIXED_SPACING_M = 50.0, 25.0, 50.0


def _uniform(classes: tuple[str, ...], spacing_m: float, until_s: int = 184) -> dict:
    """A vehicle every `spacing_m` in each of the 3 lanes, all at SPEED_MPS, classes dealt in
    turn: with a spacing dividing the 250 m sections, every section holds 250 / spacing_m
    vehicles per lane at every instant, so each Edie cell's density is 1 / spacing_m per lane
    and its flow SPEED_MPS / spacing_m."""
    per_lane = round(RING_M / spacing_m)
    return {
        float(t): [
            veh(
                n := lane * per_lane + i,
                classes[n % len(classes)],
                lane,
                (i * spacing_m + SPEED_MPS * t) % RING_M,
                SPEED_MPS,
            )
            for lane in range(3)
            for i in range(per_lane)
        ]
        for t in range(1, until_s + 1)
    }


def _density_vpm(spacing_m: float) -> float:
    return METRES_PER_MILE / spacing_m


def _flow_vph(spacing_m: float) -> float:
    return SPEED_MPS / spacing_m * SECONDS_PER_HOUR


def _ring_lake(root: Path) -> HandLake:
    """All-HV at 50 m, all-AV at 25 m and a 50 % mixed ring at 50 m, 184 s each (loading 100 s:
    the 10 whole 8 s intervals from 104 s × 4 sections = 40 cells each after it, one density bin
    per ring)."""
    hand = HandLake(root)
    hand.episode("baseline", "d32_av0", 0, _uniform(("HV",), HV_SPACING_M), seed=1)
    hand.episode("baseline", "d64_av100", 0, _uniform(("AV",), AV_SPACING_M), seed=2)
    hand.episode("baseline", "d32_av50", 0, _uniform(("AV", "HV"), MIXED_SPACING_M), seed=3)
    return hand


# With one point per class, both diagrams are the line flow = 20 m/s × density up to their
# points (32.2 and 64.4 veh/mile/lane): segregated flow is 20 m/s × k, the largest k both cover.
# One AV lane: the AVs at 1.5·k, the HVs at 0.75·k, both at their last point at k = 1 / 37.5 m
# per lane; two AV lanes stop at k = 1 / 75 m (the HVs' last point at 1.5·k).
SEGREGATED_VPH = SPEED_MPS / 37.5 * SECONDS_PER_HOUR  # 1920
BASELINE_VPH = _flow_vph(MIXED_SPACING_M)  # 1440
PAPER_50_VPH = 130.0


def test_single_class_fd_reads_the_single_class_rings_after_loading(tmp_path: Path) -> None:
    hand = _ring_lake(tmp_path / "lake")
    with hand.connect() as con:
        fd = pl.from_arrow(fetch(con, "single_class_fd", of_run=RUN))
        later = pl.from_arrow(fetch(con, "single_class_fd", of_run=RUN, from_s=140.0))
    assert sorted(fd["scenario"].unique().to_list()) == ["d32_av0", "d64_av100"]  # not d32_av50
    assert fd.group_by("scenario", "cls").len().sort("scenario").rows() == [
        ("d32_av0", "HV", 40),
        ("d64_av100", "AV", 40),
    ]
    assert fd["t0_s"].min() == 104.0 and later["t0_s"].min() == 144.0
    for cls, spacing in (("HV", HV_SPACING_M), ("AV", AV_SPACING_M)):
        c = fd.filter(pl.col("cls") == cls)
        np.testing.assert_allclose(c["density_vpm_lane"], _density_vpm(spacing), rtol=1e-9)
        np.testing.assert_allclose(c["flow_vph_lane"], _flow_vph(spacing), rtol=1e-9)


def _summary(root: Path, *args: str) -> str:
    if not (root / "catalog.duckdb").exists():
        build_catalog(root, install=install)
    return run_cli("queries", "summary", "--lake", str(root), "--run", RUN, *args).stdout


def _row(text: str, label: str, sep: str) -> list[str]:
    """The cells of the summary row whose label is `label` (text: 2 spaces apart; markdown)."""
    for line in text.splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split(sep)]
        cells = [c for c in cells if c]
        if cells and cells[0] == label:
            return cells
    raise AssertionError(f"no row {label!r} in\n{text}")


def test_the_summary_carries_the_bound_where_the_run_has_single_class_rings(
    tmp_path: Path,
) -> None:
    hand = _ring_lake(tmp_path / "lake")
    s = json.loads(_summary(hand.root, "--json"))
    b = s["segregation_bound_vph_lane"]["50"]
    assert b["segregated_max_vph_lane"] == pytest.approx(SEGREGATED_VPH, rel=1e-9)
    assert b["baseline_max_vph_lane"] == pytest.approx(BASELINE_VPH, rel=1e-9)
    assert b["bound"] == pytest.approx(SEGREGATED_VPH - BASELINE_VPH, rel=1e-9)  # 480
    assert b["lanes_av"] == 1 and b["at_edge"] == "AV and HV"
    assert b["fraction_of_paper"] == pytest.approx(480.0 / PAPER_50_VPH, rel=1e-9)
    assert b["paper"] == PAPER_50_VPH and "not a measurement of mixed traffic" in b["is"]
    text = _summary(hand.root)
    assert _row(text, BOUND_ROW, "  ")[1:] == [
        "480 (at the edge of the measured range)",
        "130",
        "veh/h/lane",
        "-",
    ]
    assert _row(text, FRACTION_ROW, "  ")[1] == "369 %"
    assert "the AV and HV at their densest measured point" in text
    markdown = _summary(hand.root, "--markdown")
    assert _row(markdown, BOUND_ROW, "|")[1] == "480 (at the edge of the measured range)"


def test_the_summary_says_not_measured_where_the_run_has_no_single_class_rings(
    tmp_path: Path,
) -> None:
    hand = _lake(tmp_path / "lake")  # d40_av50 and d70_av50 only
    s = json.loads(_summary(hand.root, "--json"))
    b = s["segregation_bound_vph_lane"]["50"]
    assert b["bound"] is None and b["fraction_of_paper"] is None
    assert b["not_measured"] == NO_RINGS
    for text, sep in ((_summary(hand.root), "  "), (_summary(hand.root, "--markdown"), "|")):
        assert _row(text, BOUND_ROW, sep)[1:3] == [NO_RINGS, "130"]
        assert _row(text, FRACTION_ROW, sep)[1] == "-"


def test_the_report_sets_the_bound_in_its_headline_table_and_on_the_max_flow_figure(
    tmp_path: Path,
) -> None:
    from lake.catalog import connect
    from viz.report import headline_html
    from viz.report.context import Context
    from viz.report.figures_game import fundamental_diagrams

    hand = _ring_lake(tmp_path / "lake")  # and DRL as no control, for the report's benchmark
    hand.episode("eval", "d32_av50", 0, _uniform(("AV", "HV"), MIXED_SPACING_M), seed=3)
    build_catalog(hand.root, install=install)
    with connect(hand.root) as con:
        ctx = Context(con, RUN)
        _, page = headline_html(ctx)
        figure = fundamental_diagrams(ctx)
        spec = figure.chart.to_dict()  # the chart validates with the marker's layer
    assert "segregation bound 50% AV: perfect segregation − no control" in page
    assert "<td>480 (at the edge of the measured range)</td><td>130</td>" in page
    assert "at the edge of the measured range: the AV and HV at their densest measured" in page
    assert "segregation bound / paper&#x27;s gain</td><td>369 %</td>" in page
    assert "<td>480</td><td>130</td>" in figure.table_html
    marks = [layer["mark"] for panel in spec["hconcat"] for layer in panel["layer"]]
    assert {"type": "point", "shape": "diamond", "size": 90, "filled": True, "color": "black"} in (
        marks
    )
