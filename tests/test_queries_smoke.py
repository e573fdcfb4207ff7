"""The query macros on the real smoke lake: data tests, and each relation against plain numpy."""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import duckdb
import numpy as np
import pyarrow.dataset as ds
import pytest
from conftest import run_cli

from bench.metrics import SUITE, bench_metrics
from lake.catalog import connect
from queries.relations import RELATIONS, fetch
from queries.significance import lane_change_significance

RING_M, SECTIONS, LENGTH_M, MIN_GAP_M = 1000.0, 4, 5.0, 2.5
STEP_S = 1.0


@dataclass
class Steps:
    """The smoke lake's steps as numpy columns, read with pyarrow (not DuckDB), plus the
    integer id of each row's (phase, scenario, episode) and its list of keys."""

    keys: list[tuple[str, str, int]]
    ep: np.ndarray
    t: np.ndarray
    veh: np.ndarray
    is_av: np.ndarray
    lane: np.ndarray
    pos: np.ndarray
    speed: np.ndarray
    leader: np.ndarray  # -1 where null
    gap: np.ndarray  # NaN where null
    lane_change: np.ndarray
    seeds: dict[tuple[str, str, int], int]
    sim_s: dict[tuple[str, str, int], float]


@pytest.fixture(scope="module")
def steps(smoke_lake: Path) -> Steps:
    table = ds.dataset(smoke_lake / "steps", format="parquet", partitioning="hive").to_table()
    col = {name: table.column(name).to_numpy(zero_copy_only=False) for name in table.column_names}
    phase, scenario = col["phase"].astype(str), col["scenario"].astype(str)
    tags = np.char.add(np.char.add(phase, "|"), np.char.add(scenario, "|"))
    tags = np.char.add(tags, col["episode"].astype(str))
    unique, ep = np.unique(tags, return_inverse=True)
    keys = [(p, s, int(e)) for p, s, e in (u.split("|") for u in unique)]
    episodes = ds.dataset(smoke_lake / "episodes", format="parquet", partitioning="hive")
    records = episodes.to_table().to_pylist()
    by_key = {(r["phase"], r["scenario"], r["episode"]): r for r in records}
    return Steps(
        keys=keys,
        ep=ep,
        t=col["t"].astype(np.float64),
        veh=col["veh"],
        is_av=col["cls"].astype(str) == "AV",
        lane=col["lane"].astype(np.int64),
        pos=col["pos_m"].astype(np.float64),
        speed=col["speed_mps"].astype(np.float64),
        leader=table.column("leader").fill_null(-1).to_numpy(),
        gap=table.column("gap_m").to_numpy(zero_copy_only=False).astype(np.float64),
        lane_change=col["lane_change"],
        seeds={k: by_key[k]["seed"] for k in keys},
        sim_s={k: by_key[k]["sim_s"] for k in keys},
    )


@pytest.fixture(scope="module")
def con(smoke_lake: Path) -> Iterator[duckdb.DuckDBPyConnection]:
    with connect(smoke_lake) as c:
        yield c


def _by_key(rows: list[dict], *fields: str) -> dict[tuple, dict]:
    return {(r["phase"], r["scenario"], r["episode"], *(r[f] for f in fields)): r for r in rows}


def _step_index(s: Steps) -> tuple[np.ndarray, np.ndarray]:
    """Each row's (episode, t) group, and the group's (ep, t) pairs."""
    pairs, group = np.unique(np.stack([s.ep, s.t]), axis=1, return_inverse=True)
    return group.ravel(), pairs


# ---------------------------------------------------------------------------------------------
# data tests


def test_data_tests_return_no_rows(con: duckdb.DuckDBPyConnection, smoke_lake: Path) -> None:
    names = [
        name
        for (name,) in con.sql(
            "select function_name from duckdb_functions() "
            "where function_type = 'table_macro' and function_name like 'test_%'"
        ).fetchall()
    ]
    assert len(names) >= 6
    for name in names:
        assert con.sql(f"select * from {name}()").fetchall() == [], name


def test_every_relation_answers_from_any_working_directory(
    smoke_lake: Path, tmp_path: Path
) -> None:
    for name in RELATIONS:
        out = run_cli(
            "lake", "--lake", str(smoke_lake.resolve()), "sql", f"select count(*) from {name}()",
            cwd=tmp_path,
        ).stdout  # fmt: skip
        assert "count_star()" in out, (name, out)


# ---------------------------------------------------------------------------------------------
# relations against numpy


def test_edie_cells_match_numpy(steps: Steps, con: duckdb.DuckDBPyConnection) -> None:
    s, dx, dt = steps, RING_M / SECTIONS, 8.0
    d = s.speed * STEP_S
    assert d.max() < dx  # a step crosses at most one section boundary
    x1, x0 = s.pos, s.pos - d
    boundary = np.floor(x1 / dx) * dx  # start of the section the step ends in (unwrapped)
    crosses = x0 < boundary
    t0 = np.floor((s.t - STEP_S / 2) / dt) * dt
    n_t0 = int(t0.max() / dt) + 1
    ttd = np.zeros((len(s.keys), n_t0, SECTIONS, 2))
    tts = np.zeros_like(ttd)
    cls = (~s.is_av).astype(int)  # 0 AV, 1 HV
    cell = (s.ep, (t0 / dt).astype(int))
    end_section = (np.floor(x1 / dx).astype(int)) % SECTIONS
    first = np.where(crosses, boundary - x0, d)
    with np.errstate(invalid="ignore", divide="ignore"):
        first_s = np.where(d > 0, first / d * STEP_S, STEP_S)
    start_section = np.where(crosses, end_section - 1, end_section) % SECTIONS
    np.add.at(ttd, (*cell, start_section, cls), first)
    np.add.at(tts, (*cell, start_section, cls), first_s)
    np.add.at(ttd, (*cell, end_section, cls), np.where(crosses, x1 - boundary, 0.0))
    np.add.at(tts, (*cell, end_section, cls), np.where(crosses, STEP_S - first_s, 0.0))

    got = _by_key(fetch(con, "edie_cells").to_pylist(), "t0_s", "section", "cls")
    whole = sum(int(s.sim_s[k] // dt) for k in s.keys)
    assert len(got) == whole * SECTIONS * 3
    for (phase, scenario, episode, t0_s, section, c), row in got.items():
        e = s.keys.index((phase, scenario, episode))
        i = int(t0_s / dt)
        want = {"AV": [0], "HV": [1], "ALL": [0, 1]}[c]
        assert row["ttd_m"] == pytest.approx(ttd[e, i, section, want].sum(), abs=1e-3)
        assert row["tts_s"] == pytest.approx(tts[e, i, section, want].sum(), abs=1e-6)
        area = dx * dt
        assert row["density_vpkm_lane"] == pytest.approx(row["tts_s"] / area * 1000 / 3)
        if row["tts_s"] > 0:
            assert row["speed_mps"] == pytest.approx(row["ttd_m"] / row["tts_s"])
        else:  # no vehicle-time in the cell: no speed
            assert row["speed_mps"] is None


def _find(parent: dict[int, int], v: int) -> int:
    """The root of v's set in a union-find forest (v joins as its own set)."""
    while parent.setdefault(v, v) != v:
        v = parent[v]
    return v


def _numpy_platoons(s: Steps, rows: np.ndarray, net_m: float, d0_m: float, h_s: float) -> dict:
    """Platoons by walking the links: union-find over linked AV pairs, per step."""
    group, pairs = _step_index(s)
    out = {}
    for g in np.unique(group[rows]):
        r = rows[group[rows] == g]
        av = {int(v) for v in s.veh[r][s.is_av[r]]}
        parent: dict[int, int] = {}
        for i in r:
            follower, leader = int(s.veh[i]), int(s.leader[i])
            if follower in av and leader in av and s.gap[i] - net_m <= s.speed[i] * h_s + d0_m:
                parent[_find(parent, follower)] = _find(parent, leader)
        members = set(parent)
        n_platoons = len({_find(parent, v) for v in members})
        key = s.keys[int(pairs[0, g])]
        out[(*key, float(pairs[1, g]))] = (len(av), len(members), n_platoons)
    return out


@pytest.mark.parametrize("reading", ["net_of_min_gap", "literal"])
def test_platoons_match_numpy(steps: Steps, con: duckdb.DuckDBPyConnection, reading: str) -> None:
    s = steps
    wanted = [i for i, k in enumerate(s.keys) if k[0] in ("baseline", "eval") and k[2] == 0]
    rows = np.flatnonzero(np.isin(s.ep, wanted))
    net = MIN_GAP_M if reading == "net_of_min_gap" else 0.0
    expected = _numpy_platoons(s, rows, net, 1.0, 1.0)
    got = _by_key(
        fetch(con, "platoons", net_of_min_gap=reading == "net_of_min_gap").to_pylist(), "t"
    )
    assert sum(n for _, n, _ in expected.values()) > 0  # the comparison is not vacuous
    for key, (n_av, n_in, n_platoons) in expected.items():
        row = got[key]
        assert (row["n_av"], row["n_av_in_platoons"], row["n_platoons"]) == (n_av, n_in, n_platoons)
        assert row["b"] == pytest.approx((n_in - n_platoons) / n_av)


def _numpy_hellinger(s: Steps, cells: int = 10) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    group, pairs = _step_index(s)
    cell = np.floor(s.pos / (RING_M / cells)).astype(int) % cells
    counts = np.zeros((pairs.shape[1], 3, cells, 2))
    np.add.at(counts, (group, s.lane, cell, (~s.is_av).astype(int)), 1.0)
    share = counts / counts.sum(axis=(1, 2), keepdims=True)
    lanes = share.sum(axis=2)
    h1 = np.sqrt(0.5 * ((np.sqrt(lanes[..., 0]) - np.sqrt(lanes[..., 1])) ** 2).sum(axis=1))
    h2 = np.sqrt(0.5 * ((np.sqrt(share[..., 0]) - np.sqrt(share[..., 1])) ** 2).sum(axis=(1, 2)))
    return pairs, h1, h2


# the default (read from the catalog's table), a computed count of cells, and one past the
# 16 cells whose counts the computation packs into one integer per lane
@pytest.mark.parametrize("cells", [10, 7, 20])
def test_hellinger_matches_numpy(steps: Steps, con: duckdb.DuckDBPyConnection, cells: int) -> None:
    pairs, h1, h2 = _numpy_hellinger(steps, cells)
    got = _by_key(fetch(con, "hellinger", cells=cells).to_pylist(), "t")
    assert len(got) == pairs.shape[1]
    for g in range(pairs.shape[1]):
        row = got[(*steps.keys[int(pairs[0, g])], float(pairs[1, g]))]
        assert (row["h1"], row["h2"]) == pytest.approx((h1[g], h2[g]), abs=1e-7)


def _numpy_dispersion(s: Steps) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    group, pairs = _step_index(s)

    def sd(x: np.ndarray, g: np.ndarray) -> np.ndarray:
        n = np.bincount(g, minlength=pairs.shape[1])
        mean = np.bincount(g, x, minlength=pairs.shape[1]) / n
        var = np.bincount(g, (x - mean[g]) ** 2, minlength=pairs.shape[1]) / n
        with np.errstate(invalid="ignore", divide="ignore"):
            return np.sqrt(var) / mean

    has = ~np.isnan(s.gap)
    return pairs, sd(s.speed, group), sd(s.gap[has] + LENGTH_M, group[has])


# the paper's tolerances, which the short smoke episodes never meet, and looser ones they do
TOLERANCES = [(0.2, 0.35), (0.3, 0.6)]


@pytest.mark.parametrize(("speed_tol", "spacing_tol"), TOLERANCES)
def test_dispersion_and_equilibrium_match_numpy(
    steps: Steps, con: duckdb.DuckDBPyConnection, speed_tol: float, spacing_tol: float
) -> None:
    pairs, speed_sd, spacing_sd = _numpy_dispersion(steps)
    got = _by_key(fetch(con, "dispersion").to_pylist(), "t")
    for g in range(pairs.shape[1]):
        row = got[(*steps.keys[int(pairs[0, g])], float(pairs[1, g]))]
        if np.isfinite(speed_sd[g]):
            assert row["speed_sd"] == pytest.approx(speed_sd[g], rel=1e-6)
        else:  # every vehicle at standstill: no coefficient of variation
            assert row["speed_sd"] is None
        assert row["spacing_sd"] == pytest.approx(spacing_sd[g], rel=1e-6)

    expected = {}
    for e, key in enumerate(steps.keys):
        at = pairs[0] == e
        t = pairs[1, at]
        met = (t >= 100) & (speed_sd[at] < speed_tol) & (spacing_sd[at] < spacing_tol)
        run, start, found = 0, None, None
        for ti, ok in zip(t, met, strict=True):  # consecutive steps
            if not ok:
                run = 0
                continue
            start = ti if run == 0 else start
            run += 1
            if run >= 20 and found is None:
                found = float(start)
        expected[key] = found
    rows = fetch(con, "equilibrium", speed_tol=speed_tol, spacing_tol=spacing_tol).to_pylist()
    assert {(r["phase"], r["scenario"], r["episode"]): r["eq_t_s"] for r in rows} == expected


def test_lane_change_freq_matches_numpy(steps: Steps, con: duckdb.DuckDBPyConnection) -> None:
    s = steps
    counted = (s.t >= 100) & (s.lane_change != 0)
    n_veh = s.veh.max() + 1
    counts = np.bincount(s.ep * n_veh + s.veh, counted, minlength=len(s.keys) * n_veh)
    got = fetch(con, "lane_change_freq").to_pylist()
    assert len(got) == len(np.unique(s.ep * n_veh + s.veh))
    for r in got:
        e = s.keys.index((r["phase"], r["scenario"], r["episode"]))
        assert r["lane_changes"] == counts[e * n_veh + r["veh"]]


def _twins(s: Steps) -> list[tuple[int, int]]:
    """(eval ep, baseline ep) pairs of the same run, scenario and seed."""
    base = {(k[1], s.seeds[k]): i for i, k in enumerate(s.keys) if k[0] == "baseline"}
    return [
        (i, base[(k[1], s.seeds[k])])
        for i, k in enumerate(s.keys)
        if k[0] == "eval" and (k[1], s.seeds[k]) in base
    ]


@pytest.mark.parametrize(("speed_tol", "spacing_tol"), TOLERANCES)
def test_pareto_matches_numpy(
    steps: Steps, con: duckdb.DuckDBPyConnection, speed_tol: float, spacing_tol: float
) -> None:
    s = steps
    tolerances = {"speed_tol": speed_tol, "spacing_tol": spacing_tol, "window_s": 100}
    twins = _twins(s)
    assert len(twins) == 4  # 2 scenarios x 2 eval episodes, each with its baseline twin
    windows = {
        (r["phase"], r["scenario"], r["episode"]): (r["window_start_s"], r["window_end_s"])
        for r in fetch(con, "equilibrium", **tolerances).to_pylist()
    }
    speeds: dict[tuple[str, str, bool], list[np.ndarray]] = {}
    for ev, bl in twins:
        start, end = windows[s.keys[ev]]
        if start is None:
            continue
        for e, phase in ((ev, "eval"), (bl, "baseline")):
            at = (s.ep == e) & (s.t >= start) & (s.t < end)
            for is_av in (True, False):
                part = s.speed[at & (s.is_av == is_av)]
                speeds.setdefault((s.keys[ev][1], phase, is_av), []).append(part)
    rows = fetch(con, "pareto", **tolerances).to_pylist()
    got = {(r["scenario"], round(r["tau"], 2)): r for r in rows}
    # the looser tolerances compare some episodes (not vacuous), the paper's none (see above)
    assert any(r["n_episodes"] > 0 for r in rows) == (speed_tol > 0.2)
    assert {scenario for scenario, _ in got} == {s.keys[ev][1] for ev, _ in twins}
    for (scenario, tau), row in got.items():
        if (scenario, "eval", True) not in speeds:
            assert row["n_episodes"] == 0 and row["pareto_efficient"] is None
            continue
        mean = {k: np.concatenate(v).mean() for k, v in speeds.items() if k[0] == scenario}
        av_eval, av_base = mean[(scenario, "eval", True)], mean[(scenario, "baseline", True)]
        hv_eval, hv_base = mean[(scenario, "eval", False)], mean[(scenario, "baseline", False)]
        assert row["av_eval_mps"] == pytest.approx(av_eval, rel=1e-9)
        assert row["hv_baseline_mps"] == pytest.approx(hv_base, rel=1e-9)
        assert row["av_ok"] == (av_eval >= (1 - tau) * av_base)
        assert row["hv_ok"] == (hv_eval >= (1 - tau) * hv_base)


def test_spatial_org_gain_matches_numpy(steps: Steps, con: duckdb.DuckDBPyConnection) -> None:
    s = steps
    twins = _twins(s)
    assert len(twins) == 4  # 2 scenarios x 2 eval episodes, each with its baseline twin
    pairs, _, h2 = _numpy_hellinger(s)
    ev, bl = twins[0]
    rows = np.flatnonzero(np.isin(s.ep, [ev, bl]))
    platoons = _numpy_platoons(s, rows, MIN_GAP_M, 1.0, 1.0)
    h2_at = {(*s.keys[int(pairs[0, g])], float(pairs[1, g])): h2[g] for g in range(len(h2))}

    def m(key: tuple) -> float:
        n_av, n_in, n_platoons = platoons[key]
        return 0.5 * (n_in - n_platoons) / n_av + h2_at[key]

    got = _by_key(fetch(con, "spatial_org_gain").to_pylist(), "t")
    times = np.unique(s.t[s.ep == ev])
    for t in times:
        row = got[(*s.keys[ev], float(t))]
        assert row["twin_episode"] == s.keys[bl][2]
        expected = m((*s.keys[ev], float(t))) - m((*s.keys[bl], float(t)))
        assert row["gain"] == pytest.approx(expected, abs=1e-9)
    summary = fetch(con, "spatial_org_gain_summary").to_pylist()
    assert min(r["t"] for r in summary) >= 100
    assert {r["n_scenarios"] for r in summary} == {len({s.keys[e][1] for e, _ in twins})}


# ---------------------------------------------------------------------------------------------
# statistics and benchmark


def test_lane_change_significance_covers_each_class(con: duckdb.DuckDBPyConnection) -> None:
    records = lane_change_significance(con)
    assert records
    assert {r["cls"] for r in records} == {"AV", "HV", "ALL"}
    for r in records:
        assert 0.0 <= r["p_value"] <= 1.0
        assert r["n_eval"] > 0 and r["n_baseline"] > 0


def test_bench_metrics_figures(smoke_lake: Path) -> None:
    figures = bench_metrics(smoke_lake, repeats=1)
    by_name = {f["name"]: f for f in figures}
    main = by_name["metrics_vs_scan"]
    assert set(main) == {"name", "value", "unit", "reference", "ratio", "goal"}
    assert main["value"] > 0 and main["reference"] > 0
    assert main["ratio"] == pytest.approx(main["value"] / main["reference"])
    assert main["value"] == pytest.approx(
        by_name["metrics_materialise_vs_scan"]["value"]
        + sum(by_name[f"metrics_{name}_vs_scan"]["value"] for name in SUITE)
    )
    assert by_name["metrics_lake_rows"]["value"] > 0
