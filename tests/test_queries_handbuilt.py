"""The query macros on tiny hand-built lakes whose answers are known by construction."""

from __future__ import annotations

import math
import shutil
from pathlib import Path
from typing import Any

import duckdb
import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from scipy import stats

from collect.sim import ring_leaders
from lake import delta
from lake.catalog import build_catalog, connect, view_sql
from lake.layout import DataFile, new_token
from lake.schema import CLASSES, STEPS, VEHICLES
from lake.writer import EpisodeWriter, episode_files, file_sha256, write_run
from queries.install import BOUND, DEFAULTS, MANIFEST, SQL_DIR, install, sql_files
from queries.relations import catalog_relations, fetch
from queries.significance import lane_change_significance

RUN = "hand"
RING_M = 1000.0
LENGTH_M = 5.0
MIN_GAP_M = 2.5
TOL = 1e-6


def _profile(ring_m: float, loading_s: float = 100.0) -> dict[str, Any]:
    return {
        "name": RUN,
        "ring": {"length_m": ring_m, "lanes": 3, "sections": 4, "speed_limit_mps": 40.0},
        "vehicles": {"length_m": LENGTH_M, "min_gap_m": MIN_GAP_M},
        "sim": {"step_s": 1.0, "loading_s": loading_s},
    }


def veh(veh_id: int, cls: str, lane: int, pos_m: float, speed_mps: float, **extra) -> dict:
    """One vehicle's state at one step (leader and gap are filled in from the positions)."""
    return {"veh": veh_id, "cls": cls, "lane": lane, "pos_m": pos_m, "speed_mps": speed_mps} | extra


class HandLake:
    """A lake written through the real writer: episodes of explicit per-step vehicle states."""

    def __init__(self, root: Path, ring_m: float = RING_M, loading_s: float = 100.0) -> None:
        self.root, self.ring_m = root, ring_m
        write_run(root, RUN, _profile(ring_m, loading_s))

    def episode(
        self,
        phase: str,
        scenario: str,
        episode: int,
        steps: dict[float, list[dict]],
        *,
        seed: int = 0,
        sim_s: float | None = None,
    ) -> None:
        """Commit one episode; `steps` maps t to the vehicles' states at t."""
        rows = []
        for t, states in sorted(steps.items()):
            lane = np.array([s["lane"] for s in states], np.int8)
            pos = np.array([s["pos_m"] for s in states], np.float64)
            leader, gap = ring_leaders(lane, pos, LENGTH_M, self.ring_m)
            for i, s in enumerate(states):
                has_leader = leader[i] >= 0
                rows.append(
                    {
                        "episode": episode,
                        "t": t,
                        "x_m": 0.0,
                        "y_m": 0.0,
                        "tau_s": 1.0,
                        "lane_change": 0,
                        "action": None,
                        "reward": None,
                        "leader": int(states[leader[i]]["veh"]) if has_leader else None,
                        "gap_m": float(gap[i]) if has_leader else None,
                    }
                    | s
                )
                row = rows[-1]  # an acting AV's possible actions: those its lane allows
                acts = row["action"] is not None
                row.setdefault("could_left", bool(row["lane"] < 2) if acts else None)
                row.setdefault("could_right", bool(row["lane"] > 0) if acts else None)
        first = {s["veh"]: s for s in next(iter(steps.values()))}
        vehicles = pa.Table.from_pylist(
            [
                {
                    "episode": episode,
                    "veh": v,
                    "veh_id": f"v{v:04d}",
                    "cls": s["cls"],
                    "max_speed_mps": 30.0,
                    "depart_lane": s["lane"],
                    "depart_pos_m": s["pos_m"],
                }
                for v, s in sorted(first.items())
            ],
            schema=VEHICLES,
        )
        with EpisodeWriter(self.root, RUN, phase, scenario, episode) as w:
            w.write_steps(pa.RecordBatch.from_pylist(rows, schema=STEPS))
            w.commit(
                vehicles,
                {
                    "seed": seed,
                    "sim_s": sim_s if sim_s is not None else max(steps),
                    "step_s": 1.0,
                    "n_vehicles": len(first),
                    "n_av": sum(s["cls"] == "AV" for s in first.values()),
                    "lane_changes": sum(r["lane_change"] != 0 for r in rows),
                    "wall_s": 0.0,
                },
            )

    def connect(self) -> duckdb.DuckDBPyConnection:
        build_catalog(self.root, install=install)
        return connect(self.root)


def rows_of(con: duckdb.DuckDBPyConnection, sql: str, params: dict | None = None) -> list[dict]:
    return con.sql(sql, params=params).to_arrow_table().to_pylist()


def test_every_sql_file_defines_one_relation_named_as_the_file(tmp_path: Path) -> None:
    """Installed in the manifest's order, each `.sql` file adds exactly one relation to the
    catalog, the one of its name, and redefines none; the manifest names every file once."""
    files = sql_files()
    assert set(MANIFEST) == set(files)
    assert len(MANIFEST) == len(set(MANIFEST))
    with duckdb.connect() as con:
        for statement in view_sql(tmp_path / "no-lake"):  # the lake's own views, no rows
            con.execute(statement)
        first, *rest = MANIFEST
        assert first == "catalog_relations"  # which lists every other relation
        con.execute(files[first].read_text())
        before = set(catalog_relations(con))
        assert first in before
        for name in rest:
            con.execute(files[name].read_text(), BOUND.get(name))
            after = set(catalog_relations(con))
            assert after - before == {name}, name
            before = after


@pytest.fixture
def hand(tmp_path: Path) -> HandLake:
    return HandLake(tmp_path / "lake")


# ---------------------------------------------------------------------------------------------
# edie_cells


def test_edie_splits_a_step_that_crosses_a_section_boundary(hand: HandLake) -> None:
    # The AV drives 10 m/s from 215 m: the step ending at t = 4 goes 245 -> 255 and crosses the
    # 250 m boundary half way. The HV drives 20 m/s from 960 m, over the ring's origin at t = 2,
    # and later crosses 250 m during the step ending at t = 15.
    steps = {
        float(t): [
            veh(0, "AV", 0, 215.0 + 10.0 * t, 10.0),
            veh(1, "HV", 1, (960.0 + 20.0 * t) % RING_M, 20.0),
        ]
        for t in range(1, 21)
    }
    hand.episode("baseline", "d1_av50", 0, steps, sim_s=20.0)
    with hand.connect() as con:
        cells = rows_of(con, "select * from edie_cells() order by t0_s, section, cls")
    # 4 sections x 2 whole 8 s intervals (the interval from 16 s is cut by sim_s = 20) x 3 classes
    assert len(cells) == 24
    got = {(c["t0_s"], c["section"], c["cls"]): c for c in cells}
    expected = {  # (t0, section, cls): (ttd_m, tts_s)
        (0.0, 0, "AV"): (35.0, 3.5),
        (0.0, 1, "AV"): (45.0, 4.5),
        (8.0, 1, "AV"): (80.0, 8.0),
        (0.0, 3, "HV"): (40.0, 2.0),
        (0.0, 0, "HV"): (120.0, 6.0),
        (8.0, 0, "HV"): (130.0, 6.5),
        (8.0, 1, "HV"): (30.0, 1.5),
    }
    for key, cell in got.items():
        t0, section, cls = key
        if cls == "ALL":
            ttd = sum(expected.get((t0, section, c), (0.0, 0.0))[0] for c in CLASSES)
            tts = sum(expected.get((t0, section, c), (0.0, 0.0))[1] for c in CLASSES)
        else:
            ttd, tts = expected.get(key, (0.0, 0.0))
        assert cell["ttd_m"] == pytest.approx(ttd, abs=1e-3), key
        assert cell["tts_s"] == pytest.approx(tts, abs=1e-4), key
        if tts == 0:
            assert cell["speed_mps"] is None, key
    av = got[(0.0, 0, "AV")]
    assert av["speed_mps"] == pytest.approx(10.0, abs=1e-4)
    assert av["flow_vph_lane"] == pytest.approx(35.0 / (250 * 8) * 3600 / 3, rel=1e-4)
    assert av["density_vpkm_lane"] == pytest.approx(3.5 / (250 * 8) * 1000 / 3, rel=1e-4)
    assert av["density_vpm_lane"] == pytest.approx(3.5 / (250 * 8) * 1609.344 / 3, rel=1e-4)
    assert got[(8.0, 0, "HV")]["speed_mps"] == pytest.approx(20.0, abs=1e-4)
    assert got[(8.0, 0, "ALL")]["speed_mps"] == pytest.approx(20.0, abs=1e-4)


def test_edie_cell_size_is_a_parameter(hand: HandLake) -> None:
    steps = {float(t): [veh(0, "AV", 0, 215.0 + 10.0 * t, 10.0)] for t in range(1, 21)}
    hand.episode("baseline", "d1_av100", 0, steps, sim_s=20.0)
    with hand.connect() as con:
        cells = rows_of(
            con,
            "select * from edie_cells(dx_m := 100, dt_s := 4) where cls = 'AV' and tts_s > 0 "
            "order by t0_s, section",
        )
    # 10 sections of 100 m, 5 intervals of 4 s; the vehicle covers 205 -> 415 m
    assert {c["section"] for c in cells} == {2, 3, 4}
    assert sum(c["ttd_m"] for c in cells) == pytest.approx(200.0, abs=1e-3)
    assert sum(c["tts_s"] for c in cells) == pytest.approx(20.0, abs=1e-4)
    crossing = [c for c in cells if c["t0_s"] == 8.0]  # 295 -> 335 m crosses 300 m
    assert [(c["section"], round(c["ttd_m"], 3)) for c in crossing] == [(2, 5.0), (3, 35.0)]


# ---------------------------------------------------------------------------------------------
# lane changes


def _lane_change_lake(hand: HandLake) -> None:
    changes = {0: {50.0: 1, 100.0: -1, 150.0: 1}, 1: {}, 2: {120.0: 1}}
    classes = {0: "AV", 1: "AV", 2: "HV"}
    steps = {
        t: [
            veh(v, classes[v], v, 100.0 * v, 10.0, lane_change=changes[v].get(t, 0))
            for v in range(3)
        ]
        for t in (50.0, 99.0, 100.0, 120.0, 150.0, 200.0)
    }
    hand.episode("baseline", "d1_av67", 0, steps)


def test_lane_change_freq_counts_changes_from_the_end_of_loading(hand: HandLake) -> None:
    _lane_change_lake(hand)
    with hand.connect() as con:
        freq = rows_of(con, "select veh, cls, lane_changes from lane_change_freq() order by veh")
        everything = rows_of(
            con, "select veh, lane_changes from lane_change_freq(from_s := 0) order by veh"
        )
    assert freq == [
        {"veh": 0, "cls": "AV", "lane_changes": 2},
        {"veh": 1, "cls": "AV", "lane_changes": 0},
        {"veh": 2, "cls": "HV", "lane_changes": 1},
    ]
    assert [r["lane_changes"] for r in everything] == [3, 0, 1]


def test_a_profile_with_loading_s_50_drops_exactly_the_first_50_s(tmp_path: Path) -> None:
    """Every metric that leaves out the loading period takes it from the run's profile."""
    lake = HandLake(tmp_path / "lake", loading_s=50.0)
    classes = ("AV", "HV", "AV", "HV")
    changes = {40.0: 1, 50.0: -1, 60.0: 1}  # veh 0: one change before the loading period ends
    for phase in ("baseline", "eval"):  # twins: same seed, identical uniform rings
        steps = {
            t: [
                veh(
                    v,
                    c,
                    0,
                    (250.0 * v + 10.0 * t) % RING_M,
                    10.0,
                    lane_change=changes.get(t, 0) if v == 0 else 0,
                )
                for v, c in enumerate(classes)
            ]  # fmt: skip
            for t in np.arange(1.0, 121.0)
        }
        lake.episode(phase, "d2_av50", 0, steps, seed=7, sim_s=120.0)
    with lake.connect() as con:
        ((loading_s,),) = con.sql("select loading_s from config").fetchall()
        freq = rows_of(con, "select phase, lane_changes from lane_change_freq() where veh = 0")
        eq = rows_of(con, "select phase, eq_t_s from equilibrium()")
        fleets = rows_of(con, "select phase, fleet, n_rows from fleet_speeds() order by phase")
        ((first_gain_t,),) = con.sql("select min(t) from spatial_org_gain_summary()").fetchall()
        cells = fetch(con, "benchmark_cells", of_run=RUN).to_pylist()
        ((first_step_gain_t,),) = con.sql(
            "select min(t) from step_gains(of_run := $run)", params={"run": RUN}
        ).fetchall()
        significance = lane_change_significance(con)
    assert loading_s == 50.0
    assert sorted(r["lane_changes"] for r in freq) == [2, 2]  # t = 50 and 60, not 40
    assert sorted(r["eq_t_s"] for r in eq) == [50.0, 50.0]  # settled from t = 1 s on
    # the AVs' rows from t = 50 s on: 2 AVs x 71 steps (t = 50 ... 120 s)
    assert [(r["phase"], r["n_rows"]) for r in fleets] == [("baseline", 142), ("eval", 142)]
    assert first_gain_t == 50.0 and first_step_gain_t == 50.0
    assert min(c["t0_s"] for c in cells) == 56.0  # the first 8 s interval starting at >= 50 s
    assert {c["t0_s"] for c in cells} == set(np.arange(56.0, 120.0, 8.0))
    veh_av = next(r for r in significance if r["scenario"] == "ALL" and r["cls"] == "AV")
    assert veh_av["mean_eval"] == 1.0  # veh 0's 2 changes and veh 2's none


def test_lane_change_summary_by_class(hand: HandLake) -> None:
    _lane_change_lake(hand)
    with hand.connect() as con:
        summary = {r["cls"]: r for r in rows_of(con, "select * from lane_change_summary()")}
    assert set(summary) == {"AV", "HV", "ALL"}
    av = summary["AV"]
    assert (av["n_vehicles"], av["n_episodes"], av["mean"], av["min"], av["max"]) == (2, 1, 1, 0, 2)
    assert av["std"] == pytest.approx(math.sqrt(2))
    assert (av["q25"], av["median"], av["q75"]) == (0.5, 1.0, 1.5)
    assert summary["HV"]["std"] is None
    assert summary["ALL"]["mean"] == 1 and summary["ALL"]["std"] == pytest.approx(1.0)


def test_lane_change_significance_is_scipys_mann_whitney(hand: HandLake) -> None:
    rng = np.random.default_rng(3)
    counts = {
        "baseline": {"AV": rng.integers(2, 6, 12), "HV": rng.integers(0, 3, 12)},
        "eval": {"AV": rng.integers(0, 2, 12), "HV": rng.integers(0, 3, 12)},
    }
    for phase in ("baseline", "eval"):
        classes = ["AV"] * 12 + ["HV"] * 12
        n = np.concatenate([counts[phase]["AV"], counts[phase]["HV"]])
        steps = {
            float(t): [
                veh(v, classes[v], v % 3, 40.0 * v, 10.0, lane_change=int(t - 100 < n[v]))
                for v in range(24)
            ]
            for t in range(100, 106)
        }
        hand.episode(phase, "d1_av50", 0, steps, seed=1)
    with hand.connect() as con:
        records = {(r["scenario"], r["cls"]): r for r in lane_change_significance(con)}
    assert set(records) == {(s, c) for s in ("d1_av50", "ALL") for c in ("AV", "HV", "ALL")}
    for cls in ("AV", "HV"):
        expected = stats.mannwhitneyu(
            counts["eval"][cls], counts["baseline"][cls], method="asymptotic"
        )
        r = records[("d1_av50", cls)]
        assert r["u"] == pytest.approx(expected.statistic)
        assert r["p_value"] == pytest.approx(expected.pvalue)
        assert r["mean_eval"] == pytest.approx(counts["eval"][cls].mean())
        assert records[("ALL", cls)]["p_value"] == pytest.approx(expected.pvalue)
    assert records[("d1_av50", "AV")]["significant"]


# ---------------------------------------------------------------------------------------------
# platoons


def _platoons(con: duckdb.DuckDBPyConnection, args: str = "") -> dict:
    (row,) = rows_of(con, f"select * from platoons({args})")
    return row


def _chain(speed: float, gaps: list[float], front_m: float = 500.0) -> list[dict]:
    """AVs in lane 0, front first, each `gaps[i]` (bumper to bumper) behind the one ahead."""
    pos, states = front_m, [veh(0, "AV", 0, front_m, speed)]
    for i, gap in enumerate(gaps, start=1):
        pos -= LENGTH_M + gap
        states.append(veh(i, "AV", 0, pos % RING_M, speed))
    return states


def test_a_platoon_of_three_avs_at_gaps_just_under_the_cth_spacing(hand: HandLake) -> None:
    # u h + d0 = 10 * 1 + 1 = 11 m net of minGap, i.e. 13.5 m bumper to bumper: the first two
    # followers are 0.1 m inside it, the third 0.1 m outside.
    hand.episode("baseline", "d1_av100", 0, {1.0: _chain(10.0, [13.4, 13.4, 13.6])})
    with hand.connect() as con:
        p = _platoons(con)
        longer_headway = _platoons(con, "h_s := 1.1")
        literal = _platoons(con, "net_of_min_gap := false")
        own_min_gap = _platoons(con, "net_of_min_gap := false, d0_m := 2.5")
    assert (p["n_av"], p["n_av_in_platoons"], p["n_platoons"]) == (4, 3, 1)
    assert (p["pe"], p["ps"], p["b"]) == pytest.approx((0.75, 0.25, 0.5))
    assert (longer_headway["n_av_in_platoons"], longer_headway["n_platoons"]) == (4, 1)
    assert (literal["n_av_in_platoons"], literal["b"]) == (0, 0.0)
    assert (own_min_gap["n_av_in_platoons"], own_min_gap["b"]) == (0, 0.0)


def test_a_chain_across_the_ring_origin_is_one_platoon(hand: HandLake) -> None:
    # front AV at 10 m, followers at 990 m and 970 m (gaps 15 m <= 12 + 1 + 2.5), one far AV
    states = _chain(12.0, [15.0, 15.0], front_m=10.0) + [veh(3, "AV", 0, 500.0, 12.0)]
    hand.episode("baseline", "d1_av100", 0, {1.0: states})
    with hand.connect() as con:
        p = _platoons(con)
    assert (p["n_av"], p["n_av_in_platoons"], p["n_platoons"]) == (4, 3, 1)


def test_a_chain_that_closes_around_the_ring_is_one_platoon(hand: HandLake) -> None:
    # 25 AVs 40 m apart fill lane 1: every gap (35 m) is within 35 + 1 + 2.5 m
    states = [veh(i, "AV", 1, 40.0 * i, 35.0) for i in range(25)]
    states.append(veh(25, "HV", 0, 0.0, 35.0))
    hand.episode("baseline", "d1_av96", 0, {1.0: states})
    with hand.connect() as con:
        p = _platoons(con)
    assert (p["n_av"], p["n_av_in_platoons"], p["n_platoons"]) == (25, 25, 1)
    assert p["b"] == pytest.approx(24 / 25)


def test_an_hv_between_two_avs_breaks_the_platoon(hand: HandLake) -> None:
    states = [veh(0, "AV", 2, 300.0, 10.0), veh(1, "HV", 2, 285.0, 10.0)]
    states.append(veh(2, "AV", 2, 270.0, 10.0))
    hand.episode("baseline", "d1_av67", 0, {1.0: states, 2.0: [veh(1, "HV", 2, 285.0, 10.0)]})
    with hand.connect() as con:
        by_t = {r["t"]: r for r in rows_of(con, "select * from platoons()")}
    assert (by_t[1.0]["n_av"], by_t[1.0]["n_av_in_platoons"], by_t[1.0]["b"]) == (2, 0, 0.0)
    assert by_t[2.0]["n_av"] == 0 and by_t[2.0]["pe"] is None and by_t[2.0]["b"] is None


def _members(con: duckdb.DuckDBPyConnection, args: str = "") -> dict[float, list[int]]:
    """t -> the vehs of `platoon_members(args)` at t, in order."""
    by_t: dict[float, list[int]] = {}
    for r in rows_of(con, f"select t, veh from platoon_members({args}) order by t, veh"):
        by_t.setdefault(r["t"], []).append(r["veh"])
    return by_t


def test_platoon_members_are_the_avs_platoons_counts(hand: HandLake) -> None:
    # t = 1: the three-AV platoon above (AV 3 is 0.1 m outside it); t = 2: an HV has cut in
    # between AVs 0 and 1, leaving AVs 1 and 2 linked behind it (gaps 5, 10, 13.4 and 13.6 m)
    broken = [veh(0, "AV", 0, 500.0, 10.0), veh(4, "HV", 0, 490.0, 10.0)]
    broken += [veh(1, "AV", 0, 475.0, 10.0), veh(2, "AV", 0, 456.6, 10.0)]
    broken.append(veh(3, "AV", 0, 438.0, 10.0))
    hand.episode("eval", "d1_av80", 0, {1.0: _chain(10.0, [13.4, 13.4, 13.6]), 2.0: broken})
    with hand.connect() as con:
        members = _members(con)
        longer_headway = _members(con, "h_s := 1.1")
        literal = _members(con, "net_of_min_gap := false")
        counts = {r["t"]: r["n_av_in_platoons"] for r in rows_of(con, "select * from platoons()")}
        (keys,) = rows_of(
            con, "select distinct run, phase, scenario, episode from platoon_members()"
        )
        columns = con.sql("select * from platoon_members()").columns
    assert members == {1.0: [0, 1, 2], 2.0: [1, 2]}
    assert longer_headway[1.0] == [0, 1, 2, 3]
    assert literal == {}
    assert counts == {t: len(vehs) for t, vehs in members.items()}
    assert keys == {"run": RUN, "phase": "eval", "scenario": "d1_av80", "episode": 0}
    assert columns == ["run", "phase", "scenario", "episode", "t", "veh"]


def test_platoon_members_of_a_closed_ring_are_every_av_of_the_lane(hand: HandLake) -> None:
    states = [veh(i, "AV", 1, 40.0 * i, 35.0) for i in range(25)]
    states.append(veh(25, "HV", 0, 0.0, 35.0))
    hand.episode("baseline", "d1_av96", 0, {1.0: states})
    with hand.connect() as con:
        assert _members(con) == {1.0: list(range(25))}


# ---------------------------------------------------------------------------------------------
# hellinger


def test_hellinger_known_distances(hand: HandLake) -> None:
    cases = {
        # all AVs in lane 0, all HVs in lane 1: fully separate
        1.0: [veh(0, "AV", 0, 10.0, 1), veh(1, "AV", 0, 510.0, 1), veh(2, "HV", 1, 10.0, 1)],
        # one AV and one HV in each of the same cells: identical distributions
        2.0: [
            veh(0, "AV", 0, 110.0, 1),
            veh(1, "AV", 2, 710.0, 1),
            veh(2, "HV", 0, 150.0, 1),
            veh(3, "HV", 2, 750.0, 1),
        ],
        # same lane, AVs in cell 0 and HVs in cell 5: laterally mixed, longitudinally apart
        3.0: [
            veh(0, "AV", 0, 10.0, 1),
            veh(1, "AV", 0, 30.0, 1),
            veh(2, "HV", 0, 510.0, 1),
            veh(3, "HV", 0, 530.0, 1),
        ],
        # p = (1/2, 1/2, 0) over lanes, q = (1, 0, 0); over cells p and q share one half
        4.0: [
            veh(0, "AV", 0, 10.0, 1),
            veh(1, "AV", 0, 30.0, 1),
            veh(2, "AV", 1, 10.0, 1),
            veh(3, "AV", 1, 30.0, 1),
            veh(4, "HV", 0, 50.0, 1),
            veh(5, "HV", 0, 70.0, 1),
            veh(6, "HV", 0, 150.0, 1),
            veh(7, "HV", 0, 170.0, 1),
        ],
        # a float32 position that rounded up to the ring length is in cell 0
        5.0: [veh(0, "AV", 0, 0.5, 1), veh(1, "HV", 0, float(np.float32(999.99999)), 1)],
        # no HVs: undefined
        6.0: [veh(0, "AV", 0, 10.0, 1)],
    }
    hand.episode("baseline", "d1_av50", 0, cases)
    with hand.connect() as con:
        got = {r["t"]: (r["h1"], r["h2"]) for r in rows_of(con, "select * from hellinger()")}
        one_cell = {r["t"]: r["h2"] for r in rows_of(con, "select * from hellinger(cells := 1)")}
    assert got[1.0] == pytest.approx((1.0, 1.0), abs=TOL)
    assert got[2.0] == pytest.approx((0.0, 0.0), abs=TOL)
    assert got[3.0] == pytest.approx((0.0, 1.0), abs=TOL)
    assert got[4.0] == pytest.approx((math.sqrt(1 - math.sqrt(0.5)), math.sqrt(0.5)), abs=TOL)
    assert got[5.0] == pytest.approx((0.0, 0.0), abs=TOL)
    assert got[6.0] == (None, None)
    # with one cell per lane the 2-D distance is the 1-D one
    for t in (1.0, 2.0, 3.0, 4.0):
        assert one_cell[t] == pytest.approx(got[t][0], abs=TOL)


# ---------------------------------------------------------------------------------------------
# dispersion and equilibrium


def _three(t: float, speeds: tuple[float, float, float], positions=(0.0, 333.0, 666.0)) -> list:
    return [veh(i, "AV" if i else "HV", 0, positions[i], speeds[i]) for i in range(3)]


def _equilibrium_lake(hand: HandLake) -> None:
    # episode 0: speeds (10, 10, 20) (sd 0.354) at 100-119 and at 136, uniform otherwise
    def speeds(t: int) -> tuple[float, float, float]:
        return (10.0, 10.0, 20.0) if 100 <= t < 120 or t == 136 else (10.0, 10.0, 10.0)

    hand.episode("baseline", "s", 0, {float(t): _three(t, speeds(t)) for t in range(1, 201)})
    # episode 1: spacings 10, 10, 980 m (sd 1.37) until 149, then even
    uneven = {float(t): _three(t, (10, 10, 10), (0.0, 15.0, 30.0)) for t in range(1, 150)}
    even = {float(t): _three(t, (10, 10, 10)) for t in range(150, 201)}
    hand.episode("baseline", "s", 1, uneven | even)
    # episode 2: never settles
    hand.episode("baseline", "s", 2, {float(t): _three(t, (1, 10, 20)) for t in range(1, 201)})


def test_dispersion_is_the_sd_of_standardised_speeds_and_spacings(hand: HandLake) -> None:
    _equilibrium_lake(hand)
    with hand.connect() as con:
        d = {
            (r["episode"], r["t"]): r
            for r in rows_of(con, "select * from dispersion() where t in (50, 110)")
        }
    assert d[(0, 50.0)]["speed_sd"] == pytest.approx(0.0, abs=TOL)
    assert d[(0, 110.0)]["speed_sd"] == pytest.approx(math.sqrt(2) / 4, rel=1e-6)
    spacings = np.array([15.0, 15.0, 970.0])
    assert d[(1, 50.0)]["spacing_sd"] == pytest.approx(spacings.std() / spacings.mean(), rel=1e-5)
    assert d[(1, 50.0)]["spacing_mean_m"] == pytest.approx(RING_M / 3, rel=1e-6)


def test_equilibrium_is_the_start_of_the_first_run_held_long_enough(hand: HandLake) -> None:
    _equilibrium_lake(hand)
    with hand.connect() as con:

        def eq(args: str = "") -> dict[int, dict]:
            return {r["episode"]: r for r in rows_of(con, f"select * from equilibrium({args})")}

        default, short_hold, early = eq(), eq("hold_s := 16"), eq("from_s := 0")
        window = eq("window_s := 60")
    # 120-135 holds only 16 s; the run from 137 holds to the end (64 s)
    assert (default[0]["eq_t_s"], default[0]["held_s"]) == (137.0, 64.0)
    assert (default[0]["window_start_s"], default[0]["window_end_s"]) == (137.0, 737.0)
    assert default[0]["window_complete"] is False
    assert (window[0]["window_end_s"], window[0]["window_complete"]) == (197.0, True)
    assert (short_hold[0]["eq_t_s"], short_hold[0]["held_s"]) == (120.0, 16.0)
    assert (early[0]["eq_t_s"], early[0]["held_s"]) == (1.0, 99.0)
    assert default[1]["eq_t_s"] == 150.0
    assert default[2]["eq_t_s"] is None and default[2]["window_end_s"] is None


# ---------------------------------------------------------------------------------------------
# pareto


def _four(av_mps: float, hv_mps: float, spread: bool = True) -> list[dict]:
    positions = (0.0, 250.0, 500.0, 750.0) if spread else (0.0, 10.0, 20.0, 30.0)
    return [
        veh(i, "AV" if i % 2 else "HV", 0, positions[i], av_mps if i % 2 else hv_mps)
        for i in range(4)
    ]


def _settled_episode(av_mps: float, hv_mps: float, spread: bool = True) -> dict[float, list]:
    """130 s that settle at 100 s (window 100-119 with window_s := 20), speeds as given there;
    outside the window the AVs crawl at 1 m/s, which must not count."""
    return {
        float(t): _four(av_mps, hv_mps, spread) if 100 <= t < 120 else _four(1.0, hv_mps, spread)
        for t in range(1, 131)
    }


def _pareto_lake(hand: HandLake) -> None:
    # s1: AVs 2.5 % slower under DRL
    hand.episode("eval", "s1", 0, _settled_episode(9.75, 10.0), seed=11)
    hand.episode("baseline", "s1", 0, _settled_episode(10.0, 10.0), seed=11)
    # s2: HVs 10 % and 5 % slower in two episodes; the second baseline twin never settles
    hand.episode("eval", "s2", 0, _settled_episode(10.0, 9.0), seed=21)
    hand.episode("baseline", "s2", 0, _settled_episode(10.0, 10.0), seed=21)
    hand.episode("eval", "s2", 1, _settled_episode(10.0, 9.5), seed=22)
    hand.episode("baseline", "s2", 1, _settled_episode(10.0, 10.0, spread=False), seed=22)
    # s3: both classes 10 % slower
    hand.episode("eval", "s3", 0, _settled_episode(9.0, 9.0), seed=31)
    hand.episode("baseline", "s3", 0, _settled_episode(10.0, 10.0), seed=31)
    # s4: the eval episode never settles
    hand.episode("eval", "s4", 0, _settled_episode(10.0, 10.0, spread=False), seed=41)
    hand.episode("baseline", "s4", 0, _settled_episode(10.0, 10.0), seed=41)


def test_pareto_verdicts_per_scenario_and_tolerance(hand: HandLake) -> None:
    _pareto_lake(hand)
    with hand.connect() as con:
        rows = rows_of(con, "select * from pareto(window_s := 20) order by scenario, tau")
    got = {(r["scenario"], round(r["tau"], 2)): r for r in rows}
    assert len(rows) == 4 * 6
    for tau in (0.0, 0.01, 0.02, 0.03, 0.04, 0.05):
        s1, s2, s3, s4 = (got[(s, tau)] for s in ("s1", "s2", "s3", "s4"))
        assert s1["av_ratio"] == pytest.approx(0.975, rel=1e-6)
        assert s1["hv_ok"] and s1["av_ok"] == (tau >= 0.03)
        assert s1["short_of"] == (None if tau >= 0.03 else "AV")
        assert s2["hv_eval_mps"] == pytest.approx(9.25, rel=1e-6) and s2["n_episodes"] == 2
        assert (s2["pareto_efficient"], s2["short_of"]) == (False, "HV")
        assert (s3["pareto_efficient"], s3["short_of"]) == (False, "AV,HV")
        assert (s4["n_eval_episodes"], s4["n_episodes"]) == (1, 0)
        assert s4["pareto_efficient"] is None and s4["av_eval_mps"] is None
    assert got[("s1", 0.05)]["pareto_efficient"] is True


def test_pareto_own_twin_window_drops_twins_that_never_settle(hand: HandLake) -> None:
    _pareto_lake(hand)
    with hand.connect() as con:
        (s2,) = rows_of(
            con,
            "select * from pareto(taus := [0.2], twin_window := 'own', window_s := 20) "
            "where scenario = 's2'",
        )
    assert (s2["n_eval_episodes"], s2["n_episodes"]) == (2, 1)
    assert s2["hv_eval_mps"] == pytest.approx(9.0, rel=1e-6)
    assert s2["pareto_efficient"] is True  # 9.0 >= 0.8 * 10


# ---------------------------------------------------------------------------------------------
# policy_check: the trained DQN against keep and random


def _policy_episode(av_rewards: list[float], av_mps: float, hv_mps: float) -> dict:
    """Steps at t = 50 (loading: a huge reward and speed that must not count), 100 and 150; two
    AVs (rewards `av_rewards[k]` at the k-th step from 100 s, split 1:3, and speeds av -/+ 2)
    and one HV."""
    steps = {}
    for k, t in enumerate((50.0, 100.0, 150.0)):
        loading = k == 0
        r = 1000.0 if loading else av_rewards[k - 1]
        av = 100.0 if loading else av_mps
        steps[t] = [
            veh(0, "AV", 0, 0.0, av - 2.0, reward=r / 4, action=0),
            veh(1, "AV", 1, 300.0, av + 2.0, reward=3 * r / 4, action=0),
            veh(2, "HV", 2, 600.0, hv_mps),
        ]
    return steps


def test_policy_check_compares_the_dqn_with_keep_and_random(hand: HandLake) -> None:
    # eval: episodes of 4 + 6 = 10 and 2 + 4 = 6 reward (mean 8); keep 9 and 9; random 5
    hand.episode("eval", "s", 0, _policy_episode([4.0, 6.0], 10.0, 8.0), seed=1)
    hand.episode("eval", "s", 1, _policy_episode([2.0, 4.0], 12.0, 8.0), seed=2)
    hand.episode("keep", "s", 0, _policy_episode([4.0, 5.0], 11.0, 9.0), seed=1)
    hand.episode("keep", "s", 1, _policy_episode([5.0, 4.0], 11.0, 9.0), seed=2)
    hand.episode("random", "s", 0, _policy_episode([2.0, 3.0], 7.0, 6.0), seed=1)
    hand.episode("baseline", "s", 0, _policy_episode([0.0, 0.0], 13.0, 12.0), seed=1)
    # a scenario without a trained DQN: no verdict
    hand.episode("keep", "u", 0, _policy_episode([1.0, 1.0], 11.0, 9.0), seed=1)
    with hand.connect() as con:
        got = {r["scenario"]: r for r in rows_of(con, "select * from policy_check()")}
        everything = rows_of(con, "select * from policy_check(from_s := 0) where scenario = 's'")
    s, u = got["s"], got["u"]
    assert (s["n_eval"], s["n_keep"], s["n_random"], s["n_baseline"]) == (2, 2, 1, 1)
    assert s["av_reward_eval"] == pytest.approx(8.0, rel=TOL)
    assert s["av_reward_keep"] == pytest.approx(9.0, rel=TOL)
    assert s["av_reward_random"] == pytest.approx(5.0, rel=TOL)
    assert s["keep_diff"] == pytest.approx(-1.0, rel=TOL)
    assert s["random_diff"] == pytest.approx(3.0, rel=TOL)
    assert (s["dqn_beats_keep"], s["dqn_beats_random"]) == (False, True)
    assert s["av_speed_eval_mps"] == pytest.approx(11.0, rel=TOL)  # (10 + 12) / 2
    assert s["av_speed_keep_mps"] == pytest.approx(11.0, rel=TOL)
    assert s["av_speed_random_mps"] == pytest.approx(7.0, rel=TOL)
    assert s["av_speed_baseline_mps"] == pytest.approx(13.0, rel=TOL)
    assert s["hv_speed_eval_mps"] == pytest.approx(8.0, rel=TOL)
    assert s["hv_speed_baseline_mps"] == pytest.approx(12.0, rel=TOL)
    assert u["av_reward_keep"] == pytest.approx(2.0, rel=TOL)
    assert u["av_reward_eval"] is None and u["dqn_beats_keep"] is None
    # from_s := 0 counts the loading step's 1000 in every episode
    assert everything[0]["av_reward_eval"] == pytest.approx(1008.0, rel=TOL)


def test_policy_gain_split_pairs_each_av_with_itself_under_keep(hand: HandLake) -> None:
    # eval episode 0: AV 0 changes lane at t = 150 (and at t = 50, in the loading period, which
    # does not count), 2 m/s faster at t = 150; episode 1: no AV changes lane. Else AV 0 at 10 m/s;
    # AV 1: eval 8, keep 9. Rewards as in `_policy_episode`.
    def episode(av0_mps: float, av1_mps: float, rewards: list[float], change: bool) -> dict:
        steps = _policy_episode(rewards, 0.0, 8.0)
        for t, states in steps.items():
            states[0] |= {"speed_mps": av0_mps + (change and t == 150.0) * 2.0}
            states[1] |= {"speed_mps": av1_mps}
            if change and t in (50.0, 150.0):
                states[0] |= {"lane_change": 1, "lane": 1}
        return steps

    hand.episode("eval", "s", 0, episode(10.0, 8.0, [4.0, 6.0], True), seed=1)
    hand.episode("eval", "s", 1, episode(10.0, 8.0, [2.0, 4.0], False), seed=2)
    hand.episode("keep", "s", 0, episode(10.0, 9.0, [4.0, 5.0], False), seed=1)
    hand.episode("keep", "s", 1, episode(10.0, 9.0, [5.0, 4.0], False), seed=2)
    hand.episode("eval", "alone", 0, episode(10.0, 8.0, [4.0, 6.0], True), seed=1)  # no keep
    with hand.connect() as con:
        alone = rows_of(con, "select * from policy_gain_split() where scenario = 'alone'")
        got = {
            r["moved"]: r
            for r in rows_of(con, "select * from policy_gain_split() where scenario = 's'")
        }
        check = rows_of(con, "select keep_diff from policy_check() where scenario = 's'")[0]
    movers, stayers = got[True], got[False]
    assert (movers["vehicle_episodes"], stayers["vehicle_episodes"]) == (1, 3)
    assert movers["avs_per_episode"] == pytest.approx(0.5) and movers["comparator"] == "keep"
    assert movers["lane_changes_per_av"] == pytest.approx(1.0)  # the loading one not counted
    assert movers["speed_diff_mps"] == pytest.approx(1.0, rel=TOL)  # (0 + 2) / 2 steps
    # stayers: AV 1 twice (-1 m/s each) and AV 0 in episode 1 (0 m/s)
    assert stayers["speed_diff_mps"] == pytest.approx(-2.0 / 3.0, rel=TOL)
    # rewards (1/4 to AV 0, 3/4 to AV 1): mover (4 + 6)/4 - (4 + 5)/4 = 0.25 over 2 episodes
    assert movers["reward_diff_per_episode"] == pytest.approx(0.125, rel=TOL)
    total = movers["reward_diff_per_episode"] + stayers["reward_diff_per_episode"]
    assert total == pytest.approx(check["keep_diff"], rel=TOL)
    # without keep twins: the groups, with null differences
    assert sorted((r["moved"], r["vehicle_episodes"]) for r in alone) == [(False, 1), (True, 1)]
    assert all(r["speed_diff_mps"] is None and r["reward_diff_per_episode"] is None for r in alone)


# ---------------------------------------------------------------------------------------------
# spatial organisation and its gain


def _mixed(t: float) -> list[dict]:
    """b = 0, h1 = h2 = 0: an AV and an HV in the same cell of lanes 0 and 1."""
    return [
        veh(0, "AV", 0, 110.0, 10.0),
        veh(1, "HV", 0, 150.0, 10.0),
        veh(2, "AV", 1, 110.0, 10.0),
        veh(3, "HV", 1, 150.0, 10.0),
    ]


def _organised(t: float) -> list[dict]:
    """b = 1/2 (a platoon of 2 AVs in lane 2), h1 = h2 = 1 (the HVs in lane 0)."""
    return [
        veh(0, "AV", 2, 200.0, 10.0),
        veh(1, "HV", 0, 500.0, 10.0),
        veh(2, "AV", 2, 185.0, 10.0),
        veh(3, "HV", 0, 700.0, 10.0),
    ]


def _gain_lake(hand: HandLake) -> None:
    ts = (99.0, 100.0, 101.0, 102.0)
    hand.episode("baseline", "s_a", 0, {t: _mixed(t) for t in ts}, seed=1)
    hand.episode("eval", "s_a", 0, {t: _organised(t) for t in ts}, seed=1)
    hand.episode("baseline", "s_b", 0, {t: _organised(t) for t in ts}, seed=2)
    hand.episode("eval", "s_b", 0, {t: _organised(t) for t in ts}, seed=2)


def test_spatial_org_combines_platooning_and_segregation(hand: HandLake) -> None:
    _gain_lake(hand)
    with hand.connect() as con:
        m = {
            (r["phase"], r["scenario"]): r
            for r in rows_of(con, "select * from spatial_org() where t = 100")
        }
        b_only = rows_of(
            con, "select m from spatial_org(a1 := 1, a2 := 0) where t = 100 and phase = 'eval'"
        )
    assert m[("baseline", "s_a")]["m"] == pytest.approx(0.0, abs=TOL)
    organised = m[("eval", "s_a")]
    assert (organised["b"], organised["h2"]) == pytest.approx((0.5, 1.0), abs=TOL)
    assert organised["m"] == pytest.approx(0.5 * 0.5 + 1.0, abs=TOL)
    assert [r["m"] for r in b_only] == pytest.approx([0.5, 0.5], abs=TOL)


def test_spatial_org_gain_against_the_baseline_twin(hand: HandLake) -> None:
    _gain_lake(hand)
    with hand.connect() as con:
        gain = rows_of(con, "select * from spatial_org_gain() order by scenario, t")
        summary = rows_of(con, "select * from spatial_org_gain_summary() order by t")
    assert len(gain) == 8
    for g in gain:
        expected = (1.25, 0.5, 1.0) if g["scenario"] == "s_a" else (0.0, 0.0, 0.0)
        assert (g["gain"], g["b_gain"], g["h2_gain"]) == pytest.approx(expected, abs=TOL)
        assert (g["phase"], g["twin_episode"]) == ("eval", 0)
    assert [s["t"] for s in summary] == [100.0, 101.0, 102.0]  # the loading period is dropped
    for s in summary:
        assert (s["n_scenarios"], s["n_episodes"]) == (2, 2)
        assert s["gain_mean"] == pytest.approx(0.625, abs=TOL)
        assert s["gain_std"] == pytest.approx(math.sqrt(2 * 0.625**2), abs=TOL)


# ---------------------------------------------------------------------------------------------
# the tables computed when the catalog is built

# relation (as called) -> (its table of baseline and eval rows, sort keys, the relation the
# table's file computes it from)
MATERIALISED = {
    "step_stats()": ("step_stats", "t", "step_stats_from_steps"),
    "edie_cells()": ("edie_cells", "section, t0_s, cls", "edie_cells_from_steps"),
    "lane_change_freq()": ("lane_change_freq", "veh", "lane_change_freq_from_stats"),
}
# the relations that select from step_stats() and so read its table at the defaults
FROM_STEP_STATS = ["step_counts", "hellinger()", "platoon_links()"]


def test_every_default_table_is_tested() -> None:
    assert sorted(name for name, *_ in MATERIALISED.values()) == sorted(DEFAULTS)
    for name, _, source in MATERIALISED.values():
        assert f"from {source}()" in sql_files()[f"{name}_defaults"].read_text(), name


PHASES = ("baseline", "train", "eval")


def _three_phases(hand: HandLake) -> None:
    """A platoon and a mix of classes in every phase, each phase its own speeds."""
    for phase, speed in zip(PHASES, (10.0, 11.0, 12.0), strict=True):
        ts = [float(t) for t in range(1, 18)]
        states = _organised(0.0) + [veh(4, "AV", 1, 300.0, speed, lane_change=1)]
        steps = {t: [dict(s, speed_mps=speed) for s in states] for t in ts}
        hand.episode(phase, "s", 0, steps, seed=1)


def test_tables_hold_no_train_rows_and_train_rows_are_computed_from_steps(hand: HandLake) -> None:
    _three_phases(hand)
    with hand.connect() as con:
        for relation, (name, order, source) in MATERIALISED.items():
            table = f"{name}_defaults"
            phases = rows_of(con, f"select distinct phase from {table} order by phase")
            assert [r["phase"] for r in phases] == ["baseline", "eval"], table
            columns = ", ".join(con.sql(f"select * from {relation}").columns)
            keys = f"run, phase, scenario, episode, {order}"
            # the table against its computation, and the relation's train rows against theirs; the
            # eval rows of a relation derived from step_stats read its table, whose rows are checked
            # against step_stats_from_steps here too
            for phase, got_from in (("train", relation), ("eval", table)):
                got = rows_of(
                    con,
                    f"select {columns} from {got_from} where phase = $phase order by {keys}",
                    {"phase": phase},
                )
                want = rows_of(
                    con,
                    f"select {columns} from {source}() where phase = $phase order by {keys}",
                    {"phase": phase},
                )
                assert got and got == want, (relation, phase)
        platoons = rows_of(con, "select phase, sum(n_av) as n_av from platoons() group by phase")
        assert {r["phase"]: r["n_av"] for r in platoons} == {p: 3 * 17 for p in PHASES}


def test_a_changed_default_moves_every_dependent_number_and_no_cached_row_is_read(
    hand: HandLake, tmp_path: Path
) -> None:
    """`parameter_defaults` is the one place of a default: a catalog installed with d0_m = -5
    (no AV is linked) and dx_m = 500 (two sections) caches its tables at those values, its
    relations give the new numbers at their defaults, and a caller asking for the old values
    gets them computed from steps, never the cached rows."""
    _three_phases(hand)
    with hand.connect() as con:
        platoons = rows_of(
            con, "select t, n_platoons from platoons() where phase = 'eval' order by t"
        )
        sections = rows_of(con, "select distinct section from edie_cells() where phase = 'eval'")
    assert sum(r["n_platoons"] for r in platoons) > 0 and len(sections) == 4
    edited = tmp_path / "sql"
    shutil.copytree(SQL_DIR, edited)
    declared = edited / "staging" / "parameter_defaults.sql"
    text = declared.read_text()
    assert "'d0_m': 1.0," in text and "'dx_m': 250," in text
    declared.write_text(text.replace("'d0_m': 1.0,", "'d0_m': -5.0,").replace("250,", "500,"))
    build_catalog(hand.root, install=lambda con: install(con, edited))
    with connect(hand.root) as con:
        (defaults,) = fetch(con, "parameter_defaults").to_pylist()
        assert (defaults["d0_m"], defaults["dx_m"], defaults["h_s"]) == (-5.0, 500, 1.0)
        keys = rows_of(con, "select distinct computed_with from step_stats_defaults")
        assert [k["computed_with"]["d0_m"] for k in keys] == [-5.0]
        keys = rows_of(con, "select distinct computed_with from edie_cells_defaults")
        assert [k["computed_with"]["dx_m"] for k in keys] == [500]
        # every dependent number moved: no link at d0_m = -5, two sections of 500 m
        moved = rows_of(con, "select t, n_platoons from platoons() where phase = 'eval' order by t")
        assert [r["t"] for r in moved] == [r["t"] for r in platoons]
        assert {r["n_platoons"] for r in moved} == {0}
        spatial = rows_of(con, "select sum(b) as b from spatial_org() where phase = 'eval'")
        assert spatial[0]["b"] == 0
        assert rows_of(
            con, "select distinct section from edie_cells() where phase = 'eval' order by 1"
        ) == [{"section": 0}, {"section": 1}]
        # the old values are computed from steps, not read from the tables cached at the new ones
        query = "select t, n_platoons from platoons(d0_m := 1.0) where phase = 'eval'"
        assert "READ_PARQUET" in con.sql(f"explain {query}").fetchall()[0][1]
        assert sorted(rows_of(con, query), key=lambda r: r["t"]) == sorted(
            platoons, key=lambda r: r["t"]
        )
        query = "select distinct section from edie_cells(dx_m := 250) where phase = 'eval'"
        assert len(rows_of(con, query)) == 4


@pytest.mark.parametrize(
    "relation",
    [
        *MATERIALISED,
        *FROM_STEP_STATS,
        "platoons()",
        "spatial_org()",
        "equilibrium()",
        "lane_change_summary()",
    ],
)
def test_an_eval_query_reads_the_tables_and_no_steps(hand: HandLake, relation: str) -> None:
    # the branch that computes train rows from steps is dropped when the query is planned
    _three_phases(hand)
    with hand.connect() as con:
        plan = con.sql(f"explain select * from {relation} where phase = 'eval'").fetchall()
        assert rows_of(con, f"select * from {relation} where phase = 'eval'")
    assert "READ_PARQUET" not in plan[0][1] or relation == "equilibrium()"
    if relation == "equilibrium()":  # it reads the episodes records, one file per episode
        assert "pos_m" not in plan[0][1] and "speed_mps" not in plan[0][1]


# ---------------------------------------------------------------------------------------------
# data tests fail where they should


def _data_test(con: duckdb.DuckDBPyConnection, name: str, *args: str) -> list[dict]:
    return rows_of(con, f"select * from {name}({', '.join(repr(a) for a in args)})")


def test_data_tests_pass_on_a_clean_lake_and_catch_each_fault(hand: HandLake) -> None:
    clean = {float(t): [veh(0, "AV", 0, 10.0 * t, 10.0)] for t in range(1, 6)}
    hand.episode("baseline", "s", 0, clean, seed=5)
    hand.episode("eval", "s", 0, clean, seed=5)
    keeps = {t: [veh(0, "AV", 0, 10.0 * t, 10.0, action=0)] for t in clean}
    hand.episode("keep", "s", 0, keeps, seed=5)  # a comparator's AV actions are in range
    with hand.connect() as con:
        assert _data_test(con, "test_steps_unique") == []
        assert _data_test(con, "test_steps_keys_not_null") == []
        assert _data_test(con, "test_actions_in_range") == []
        assert _data_test(con, "test_twins_share_seed") == []
        assert _data_test(con, "test_moves_match_speeds") == []
        assert _data_test(con, "test_step_matches_profile") == []
        assert _data_test(con, "test_steps_committed") == []

    # a duplicated row, an action out of range, one by an HV, a jump, a gap without leader
    bad = {t: [dict(s) for s in states] for t, states in clean.items()}
    bad[1.0].append(dict(bad[1.0][0]))
    bad[2.0][0]["action"] = 3
    bad[3.0].append(veh(1, "HV", 1, 500.0, 10.0, action=1))
    bad[4.0][0]["pos_m"] = 45.0
    hand.episode("eval", "s", 1, bad, seed=6)
    acting = {t: [dict(s) for s in states] for t, states in clean.items()}
    acting[5.0][0]["action"] = 0  # a baseline AV takes no action
    hand.episode("baseline", "s", 1, acting, seed=7)  # not eval 1's seed
    hand.episode("random", "s", 1, clean, seed=8)  # nor random 1's
    # a steps file with no commit record (as a writer that died before committing leaves it)
    stray = pq.read_table(episode_files(hand.root, RUN, "eval", "s", 0)["steps"])
    stray = stray.set_column(0, "episode", pa.array([9] * stray.num_rows, pa.int32()))
    orphan = DataFile(RUN, "eval", "s", 9, new_token())
    pq.write_table(stray.cast(STEPS), orphan.path(hand.root, "steps"))
    sha256 = file_sha256(orphan.path(hand.root, "steps"))
    delta.commit_file(hand.root, "steps", orphan, sha256, exclusive=False)
    with hand.connect() as con:
        assert len(_data_test(con, "test_steps_unique")) == 1
        assert {r["t"] for r in _data_test(con, "test_actions_in_range")} == {2.0, 3.0, 5.0}
        twins = _data_test(con, "test_twins_share_seed")
        assert sorted((r["phase"], r["episode"]) for r in twins) == [("eval", 1), ("random", 1)]
        assert {r["t"] for r in _data_test(con, "test_moves_match_speeds")} >= {4.0, 5.0}
        (committed,) = _data_test(con, "test_steps_committed")
        assert committed["file"] == orphan.lake_rel("steps")
        assert _data_test(con, "test_steps_keys_not_null") == []
    # a gap without a leader cannot come from ring_leaders: write the column by hand
    lone = {1.0: [veh(0, "AV", 0, 10.0, 10.0)]}
    hand.episode("baseline", "t", 0, lone)
    path = episode_files(hand.root, RUN, "baseline", "t", 0)["steps"]
    table = pq.read_table(path)
    table = table.set_column(
        table.schema.get_field_index("gap_m"), "gap_m", pa.array([3.0], pa.float32())
    )
    pq.write_table(table.cast(STEPS), path)
    with hand.connect() as con:
        assert len(_data_test(con, "test_steps_keys_not_null")) == 1


# ---------------------------------------------------------------------------------------------
# the Python loader


def test_fetch_binds_parameters_and_rejects_unknown_names(hand: HandLake) -> None:
    hand.episode("baseline", "s", 0, {1.0: _chain(10.0, [13.4])})
    with hand.connect() as con:
        assert fetch(con, "platoons").column("n_platoons").to_pylist() == [1]
        assert fetch(con, "platoons", d0_m=-5.0).column("n_platoons").to_pylist() == [0]
        with pytest.raises(ValueError, match="no parameter"):
            fetch(con, "platoons", gap_m=1.0)
        with pytest.raises(ValueError, match="not a relation"):
            fetch(con, "no_such_relation")
        with pytest.raises(ValueError, match="not a relation"):
            fetch(con, "steps", h_s=1.0)  # a view takes no parameters
        assert fetch(con, "runs", run=RUN).column("run").to_pylist() == [RUN]


def test_lane_changers_are_listed_in_ascending_order(hand: HandLake) -> None:
    """Each step's lane changers over all lanes, ascending, whichever lane and row order they
    come in (so that `step_stats_defaults` is the same table at every build)."""
    states = [
        veh(9, "AV", 0, 10.0, 10.0, lane_change=1),
        veh(1, "HV", 0, 400.0, 10.0, lane_change=-1),
        veh(7, "HV", 2, 100.0, 10.0, lane_change=1),
        veh(3, "AV", 2, 600.0, 10.0, lane_change=-1),
        veh(6, "HV", 1, 200.0, 10.0, lane_change=1),
        veh(5, "AV", 1, 700.0, 10.0),
    ]
    hand.episode("eval", "s", 0, {1.0: states, 2.0: states}, seed=1)
    hand.episode("train", "s", 0, {1.0: states, 2.0: states}, seed=1)
    with hand.connect() as con:
        for phase in ("eval", "train"):  # the table, and the train rows computed from steps
            rows = rows_of(
                con,
                "select t, lane_changers from step_stats() where phase = $phase order by t",
                {"phase": phase},
            )
            assert [r["lane_changers"] for r in rows] == [[1, 3, 6, 7, 9]] * 2, phase
