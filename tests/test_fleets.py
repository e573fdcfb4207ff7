"""Several AV fleets: a tiny profile with two dqn fleets and a keep fleet, collected through the
real CLI (SUMO, lake, catalog), its draws, checkpoints, policies, relations and resume."""

from __future__ import annotations

import dataclasses
import json
import shutil
from pathlib import Path

import duckdb
import pyarrow.compute as pc
import pyarrow.parquet as pq
import pytest
import torch
import vl_convert
from conftest import run_cli
from test_viz_report import open_report, problems

from collect.checkpoint import checkpoints
from collect.fleets import fleet_policies, new_learners
from collect.profile import fleet_counts, load_profile
from collect.train import train_scenario
from lake import delta
from lake.catalog import connect
from lake.layout import checkpoint_dir
from lake.writer import retract_episode
from queries.install import sql_files

# d25_av50: 47 vehicles, 24 AVs: 12 learn in `solo`, 6 in `pair`, 6 keep their lane.
PROFILE = """
name = "fleets"
scenarios = ["d25_av50"]
phases = ["baseline", "train", "eval"]

[sim]
sim_s = 150.0

[eval]
episodes = 2

[train]
episodes = 3
warmup_episodes = 1
sim_s = 130.0

[dqn]
batch_size = 16
target_sync_updates = 10
epsilon_decay_episodes = 2.0

[[fleets]]
name = "solo"
share = 0.5
policy = "dqn"

[[fleets]]
name = "pair"
share = 0.25
policy = "dqn"

[[fleets]]
name = "keepers"
share = 0.25
policy = "keep"
"""
SCENARIO = "d25_av50"
SHARES = {"solo": 0.5, "pair": 0.25, "keepers": 0.25}


@pytest.fixture(scope="module")
def fleet_lake(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    """(the profile file, its lake collected with the catalog, one worker)."""
    folder = tmp_path_factory.mktemp("fleets")
    profile = folder / "fleets.toml"
    profile.write_text(PROFILE)
    lake = folder / "lake"
    run_cli("ringlake", "collect", "--profile", str(profile), "--lake", str(lake),
            "--workers", "1")  # fmt: skip
    return profile, lake


def test_the_profile_declares_three_fleets_two_networks(fleet_lake: tuple[Path, Path]) -> None:
    profile = load_profile(fleet_lake[0])
    assert [f.name for f in profile.av_fleets()] == list(SHARES)
    assert profile.networks() == ("solo", "pair")


def test_vehicles_record_each_avs_fleet_as_drawn(fleet_lake: tuple[Path, Path]) -> None:
    _, lake = fleet_lake
    with connect(lake) as con:
        rows = con.execute(
            "select phase, episode, cls, fleet, count(*) from vehicles group by all order by all"
        ).fetchall()
        n_av = {
            (phase, e): n
            for phase, e, n in con.execute("select phase, episode, n_av from episodes").fetchall()
        }
        # a twin (same seed) has the same AVs in the same fleets
        differ = con.execute(
            "select count(*) from vehicles as e inner join vehicles as b "
            "using (run, scenario, episode, veh) "
            "where e.phase = 'eval' and b.phase = 'baseline' and e.fleet is distinct from b.fleet"
        ).fetchone()[0]
    assert differ == 0
    assert len(n_av) == 3 + 2 + 2
    expected_counts = dict(zip(SHARES, fleet_counts(24, tuple(SHARES.values())), strict=True))
    assert expected_counts == {"solo": 12, "pair": 6, "keepers": 6}
    found: dict[tuple[str, int], dict[str | None, int]] = {}
    for phase, e, cls, fleet, count in rows:
        if cls == "HV":
            assert fleet is None
        else:
            found.setdefault((phase, e), {})[fleet] = count
    assert set(found) == set(n_av)
    for key, counts in found.items():
        assert n_av[key] == 24
        assert counts == expected_counts, key
    # drawn per episode, not by vehicle index: the training episodes' keep fleets differ
    with connect(lake) as con:
        keepers = con.execute(
            "select episode, list(veh order by veh) from vehicles "
            "where phase = 'train' and fleet = 'keepers' group by all order by episode"
        ).fetchall()
    assert len({tuple(v) for _, v in keepers}) == 3


def test_each_dqn_fleet_has_its_own_checkpoints(fleet_lake: tuple[Path, Path]) -> None:
    _, lake = fleet_lake
    solo = checkpoints(lake, "fleets", SCENARIO, "solo")
    pair = checkpoints(lake, "fleets", SCENARIO, "pair")
    assert [n for n, _ in solo] == [2, 3] and [n for n, _ in pair] == [2, 3]  # the latest two
    assert checkpoints(lake, "fleets", SCENARIO, "keepers") == []
    assert checkpoints(lake, "fleets", SCENARIO) == []  # none for the scenario as a whole
    assert not checkpoint_dir(lake, "fleets", SCENARIO, "keepers").exists()
    a = torch.load(solo[-1][1], weights_only=False)
    b = torch.load(pair[-1][1], weights_only=False)
    assert a["updates"] > 0 and b["updates"] > 0  # both learnt after the warm-up
    # each buffer holds its own fleet's transitions: 12 and 6 AVs per transition step
    assert sum(a["stored"]) == 2 * sum(b["stored"]) > 0
    first = next(iter(a["online"]))
    assert not torch.equal(a["online"][first], b["online"][first])  # two networks
    with connect(lake) as con:
        names = {
            r[0] for r in con.sql("select checkpoint from episodes where phase = 'eval'").fetchall()
        }
    assert names == {",".join(p.relative_to(lake).as_posix() for p in (solo[-1][1], pair[-1][1]))}


def test_the_keep_fleet_never_asks_for_a_lane_change(fleet_lake: tuple[Path, Path]) -> None:
    _, lake = fleet_lake
    with connect(lake) as con:
        keep = con.execute(
            "select count(*), count(s.action), count(*) filter (where s.action != 0), "
            "count(*) filter (where s.lane_change != 0 and s.t > 100) "
            "from steps as s inner join vehicles as v using (run, phase, scenario, episode, veh) "
            "where v.fleet = 'keepers' and s.phase in ('train', 'eval') and s.t >= 100"
        ).fetchone()
        others = con.execute(
            "select count(distinct s.action) from steps as s "
            "inner join vehicles as v using (run, phase, scenario, episode, veh) "
            "where v.fleet = 'solo' and s.phase = 'train'"
        ).fetchone()[0]
    rows, actions, asked, changed = keep
    assert rows > 0 and actions == rows  # an action on every controlled row
    assert asked == 0 and changed == 0  # always 0, and no change of their own (mode 768)
    assert others > 1  # the learning fleet explores


def test_per_fleet_relations_add_up_to_the_whole(fleet_lake: tuple[Path, Path]) -> None:
    _, lake = fleet_lake
    with connect(lake) as con:
        av_rows = dict(
            con.execute(
                "select phase, count(*) from steps where cls = 'AV' and t >= 100 group by all"
            ).fetchall()
        )
        av_changes = dict(
            con.execute(
                "select phase, sum(lane_changes) from lane_change_freq() where cls = 'AV' "
                "group by all"
            ).fetchall()
        )
        speeds = con.execute(
            "select phase, fleet, n_avs, n_rows, mean_speed_mps from fleet_speeds() order by all"
        ).fetchall()
        direct = {
            (phase, fleet): mean
            for phase, fleet, mean in con.execute(
                "select s.phase, v.fleet, avg(cast(s.speed_mps as double)) from steps as s "
                "inner join vehicles as v using (run, phase, scenario, episode, veh) "
                "where s.cls = 'AV' and s.t >= 100 group by all"
            ).fetchall()
        }
        changes = con.execute(
            "select phase, fleet, n_episodes, n_avs, lane_changes from fleet_lane_changes()"
        ).fetchall()
        # from the first step under control on (a change completed at t = 100 s was LC2013's)
        keep_changes = con.execute(
            "select phase, lane_changes from fleet_lane_changes(from_s := 101) "
            "where fleet = 'keepers' and phase != 'baseline' order by phase"
        ).fetchall()
        # tolerances so wide that every episode settles at once: every pair is sampled
        lax = "speed_tol := 100, spacing_tol := 100, hold_s := 1, window_s := 30"
        pareto = con.execute(
            f"select tau, fleet, n_episodes, n_av_rows, fleet_ratio, hv_ratio, fleet_ok, hv_ok, "
            f"pareto_efficient from fleet_pareto({lax})"
        ).fetchall()
        windows = con.execute(
            f"select count(*) from steps as s inner join pareto_windows({lax}) as w "
            "using (run, phase, scenario, episode) "
            "where s.phase = 'eval' and s.cls = 'AV' and s.t >= w.start_s and s.t < w.end_s"
        ).fetchone()[0]
        classes = con.execute(f"select tau, hv_ratio from pareto({lax})").fetchall()
    episodes = {"baseline": 2, "train": 3, "eval": 2}
    assert {p for p, *_ in speeds} == set(episodes)
    for phase, n in episodes.items():
        mine = [r for r in speeds if r[0] == phase]
        assert sorted(r[1] for r in mine) == sorted(SHARES)  # one row per fleet
        assert sum(r[2] for r in mine) == 24 * n  # AV-episodes
        assert sum(r[3] for r in mine) == av_rows[phase]  # AV-timesteps
        for _, fleet, _, _, mean in mine:
            assert mean == pytest.approx(direct[(phase, fleet)], rel=1e-9)
        lc = [r for r in changes if r[0] == phase]
        assert sorted(r[1] for r in lc) == sorted(SHARES)
        assert all(r[2] == n for r in lc)
        assert sum(r[3] for r in lc) == 24 * n
        assert sum(r[4] for r in lc) == av_changes[phase]
    assert keep_changes == [("eval", 0), ("train", 0)]
    taus = sorted({tau for tau, *_ in classes})
    assert len(pareto) == len(taus) * len(SHARES)  # one row per fleet and tau
    assert {(r[0], r[1]) for r in pareto} == {(tau, f) for tau in taus for f in SHARES}
    hv = dict(classes)
    for tau, _, n_episodes, n_rows, ratio, hv_ratio, ok, hv_ok, both in pareto:
        assert n_episodes == 2 and n_rows > 0
        assert hv_ratio == pytest.approx(hv[tau])
        assert ok == (ratio >= 1 - tau) and both == (ok and hv_ok)
    assert sum(r[3] for r in pareto if r[0] == taus[0]) == windows > 0


def test_eval_with_fleets_verifies(fleet_lake: tuple[Path, Path]) -> None:
    """An eval episode re-simulated from the checkpoints its record names (one per network)."""
    _, lake = fleet_lake
    out = run_cli("collect", "verify", "--lake", str(lake), "--run", "fleets", "--phase", "eval",
                  "--scenario", SCENARIO, "--episode", "1")  # fmt: skip
    assert "steps hash matches" in out.stdout


def test_a_cut_training_resumes_each_fleet_to_the_same_hashes(
    fleet_lake: tuple[Path, Path], tmp_path: Path
) -> None:
    """Training episode 2 withdrawn: the resume loads both networks' checkpoints after episode
    2, rebuilds both buffers from the lake, and plays episode 2 to the same hash."""
    profile, lake = fleet_lake
    cut = tmp_path / "cut"
    shutil.copytree(lake, cut)

    def train_hashes(at: Path) -> dict[int, str]:
        return {
            f.episode: pq.read_table(f.path(at, "episodes"))["steps_sha256"][0].as_py()
            for f in delta.committed_files(at, "episodes")
            if f.phase == "train"
        }

    expected = train_hashes(lake)
    assert retract_episode(cut, "fleets", "train", SCENARIO, 2)
    for fleet in ("solo", "pair"):  # as a kill after episode 2's checkpoint would leave them
        assert [n for n, _ in checkpoints(cut, "fleets", SCENARIO, fleet)] == [2, 3]
    run_cli("collect", "run", "--profile", str(profile), "--lake", str(cut), "--phases",
            "train", "--workers", "1")  # fmt: skip
    assert train_hashes(cut) == expected
    for fleet in ("solo", "pair"):
        saved = checkpoints(cut, "fleets", SCENARIO, fleet)
        assert [n for n, _ in saved] == [2, 3]
        again = torch.load(saved[-1][1], weights_only=False)
        before = torch.load(checkpoints(lake, "fleets", SCENARIO, fleet)[-1][1], weights_only=False)
        assert again["stored"] == before["stored"]
        for name, tensor in before["online"].items():
            assert torch.equal(again["online"][name], tensor), (fleet, name)
    assert sorted(expected) == [0, 1, 2]


def test_the_report_shows_every_fleet(fleet_lake: tuple[Path, Path], tmp_path: Path) -> None:
    _, lake = fleet_lake
    out = run_cli("viz", "report", "--lake", str(lake), "--run", "fleets", "--out",
                  str(tmp_path), "--window", "loaded")  # fmt: skip
    assert "figure(s) drawn" in out.stdout
    spec = json.loads((tmp_path / "fleets" / "figures" / "fleets.vl.json").read_text())
    rows = [r for values in spec["datasets"].values() for r in values]
    assert {(r["fleet"], r["phase"]) for r in rows} == {
        (f, p) for f in SHARES for p in ("eval", "baseline")
    }
    svg = vl_convert.vegalite_to_svg(spec)  # a valid Vega-Lite spec, drawn with its bars
    assert svg.count("<path") >= len(SHARES) * 2
    page = (tmp_path / "fleets" / "index.html").read_text()
    assert "AVs by fleet" in page
    for fleet in SHARES:
        assert f"<td>{fleet}</td>" in page
    # drawn in the headless browser, as the other figures are (tests/test_viz_report.py)
    drawn = open_report(tmp_path / "fleets" / "index.html", tmp_path / "chromium",
                        tmp_path / "browser")  # fmt: skip
    errors, requests = problems(drawn["events"])
    assert drawn["state"] == "done" and errors == [] and requests == []
    assert "fleets" in drawn["status"]["drawn"]
    (chart,) = [c for c in drawn["charts"] if c[0] == "fleets"]
    _, tag, width, height, inked = chart
    assert tag in ("CANVAS", "svg") and width >= 200 and height >= 150
    assert inked >= 2000  # bars, not an empty frame


def test_rounds_of_two_actors_train_each_fleet(
    fleet_lake: tuple[Path, Path], tmp_path: Path
) -> None:
    """`train.actors = 2`: the actors play every fleet's policy with the round's weights of each
    network, and the learner stores and updates per network: the same lake whatever the
    workers, checkpoints per network after each round, the keep fleet at action 0."""
    text = fleet_lake[0].read_text().replace("[train]\n", "[train]\nactors = 2\n")
    profile = tmp_path / "fleets_k2.toml"
    profile.write_text(text)
    hashes = []
    for workers in (1, 2):
        lake = tmp_path / f"w{workers}"
        run_cli("collect", "run", "--profile", str(profile), "--lake", str(lake), "--phases",
                "train", "--workers", str(workers))  # fmt: skip
        hashes.append(
            {
                f.episode: pq.read_table(f.path(lake, "episodes"))["steps_sha256"][0].as_py()
                for f in delta.committed_files(lake, "episodes")
            }
        )
        for fleet in ("solo", "pair"):
            saved = checkpoints(lake, "fleets", SCENARIO, fleet)
            assert [n for n, _ in saved] == [2, 3]  # rounds (0, 1) and (2)
            assert torch.load(saved[-1][1], weights_only=False)["updates"] > 0
    assert sorted(hashes[0]) == [0, 1, 2] and hashes[0] == hashes[1]
    keepers = {
        f.episode: pc.filter(table["veh"], pc.equal(table["fleet"], "keepers"))
        for f in delta.committed_files(lake, "vehicles")
        if (table := pq.read_table(f.path(lake, "vehicles")))
    }
    for f in delta.committed_files(lake, "steps"):
        steps = pq.read_table(f.path(lake, "steps"), columns=["veh", "action"])
        mine = pc.filter(steps["action"], pc.is_in(steps["veh"], keepers[f.episode]))
        assert len(keepers[f.episode]) == 6 and mine.null_count < len(mine)
        assert pc.max(mine).as_py() == 0  # keep, wherever they act


def test_a_shared_network_learns_from_both_fleets(tmp_path: Path) -> None:
    """`shares_network_with`: the two dqn fleets drive by one network, which stores both
    fleets' transitions and has the one checkpoint folder."""
    path = tmp_path / "shared.toml"
    path.write_text(
        PROFILE.replace('name = "pair"\n', 'name = "pair"\nshares_network_with = "solo"\n')
    )
    profile = load_profile(path)
    profile = dataclasses.replace(profile, train=dataclasses.replace(profile.train, episodes=2))
    assert profile.networks() == ("solo",)
    (net,) = new_learners(profile, SCENARIO)
    assert net.fleets == (0, 1) and not net.every_fleet  # solo's and pair's AVs, not the keepers

    solo = object()
    policies = fleet_policies(profile, {"solo": solo})
    assert policies[0] is solo and policies[1] is solo and policies[2] is not solo

    train_scenario(profile, tmp_path / "lake", "shared", SCENARIO)
    saved = checkpoints(tmp_path / "lake", "shared", SCENARIO, "solo")
    assert [n for n, _ in saved] == [1, 2]
    assert not checkpoint_dir(tmp_path / "lake", "shared", SCENARIO, "pair").exists()
    state = torch.load(saved[-1][1], weights_only=False)
    decisions = round((profile.train.sim_s - profile.sim.loading_s) / profile.sim.step_s) + 1
    # 12 + 6 AVs per transition, one transition fewer than decisions per episode
    assert state["stored"] == [(decisions - 1) * 18] * 2


def test_vehicle_fleets_reads_a_lake_from_before_fleets() -> None:
    """A lake collected before fleets has no `vehicles.fleet`: its AVs are in the one fleet
    `all`, so the per-fleet relations (and the catalog that binds them) read it too (from the
    catalog's `vehicle_records`, the vehicles view as a table)."""
    con = duckdb.connect()
    keys = "'r' as run, 'eval' as phase, 's' as scenario, 0 as episode, v as veh"
    cls = "case when v < 2 then 'AV' else 'HV' end as cls"
    view = sql_files()["vehicle_fleets"].read_text()
    con.execute(f"create table vehicle_records as select {keys}, {cls} from range(3) as t(v)")
    con.execute(view)
    assert con.sql("select veh, fleet from vehicle_fleets order by veh").fetchall() == [
        (0, "all"), (1, "all"), (2, None)
    ]  # fmt: skip
    con.execute(
        f"create or replace table vehicle_records as select {keys}, {cls}, "
        "case when v < 2 then 'f' || v end as fleet from range(3) as t(v)"
    )
    con.execute(view)
    assert con.sql("select veh, fleet from vehicle_fleets order by veh").fetchall() == [
        (0, "f0"), (1, "f1"), (2, None)
    ]  # fmt: skip
