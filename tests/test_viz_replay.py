"""The Rerun replay, written through the real CLI and read back through Rerun's own RRD reader."""

from __future__ import annotations

import shutil
import subprocess
import sys
from collections import defaultdict
from pathlib import Path

import numpy as np
import pyarrow as pa
import pytest
import torch
from conftest import run_cli
from rerun.chunk import RrdReader

from collect.checkpoint import digest_path
from lake.catalog import connect
from lake.writer import file_sha256

KEY = ("smoke", "baseline", "d25_av50", 1)  # the smoke scenario with lane changes in it
WHERE = "run = ? and phase = ? and scenario = ? and episode = ?"


def read_rrd(path: Path) -> dict[str, list[tuple[bool, pa.RecordBatch]]]:
    """entity path -> [(is_static, record batch)] of the file's recording."""
    chunks = defaultdict(list)
    for chunk in RrdReader(path).store().stream():
        chunks[chunk.entity_path].append((chunk.is_static, chunk.to_record_batch()))
    return chunks


def temporal(chunks: list[tuple[bool, pa.RecordBatch]], component: str) -> tuple[list, list]:
    """(sim_time [s], component values) over an entity's temporal chunks, in time order."""
    times, values = [], []
    for is_static, batch in chunks:
        if not is_static and component in batch.schema.names:
            times += [d.total_seconds() for d in batch.column("sim_time").to_pylist()]
            values += batch.column(component).to_pylist()
    order = np.argsort(times, kind="stable")
    return [times[i] for i in order], [values[i] for i in order]


def replay(lake: Path, out: Path, *extra: str) -> subprocess.CompletedProcess:
    run, phase, scenario, episode = KEY
    return run_cli(
        "viz", "replay", "--lake", str(lake), "--run", run, "--phase", phase,
        "--scenario", scenario, "--episode", str(episode), "--out", str(out), *extra,
    )  # fmt: skip


@pytest.fixture(scope="module")
def recording(smoke_lake: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("replay") / "episode.rrd"
    result = replay(smoke_lake, out)
    assert "130 vehicles" not in result.stdout  # d25_av50 is the 47-vehicle scenario
    return out


def test_rrd_verifies_and_opens_laid_out(recording: Path) -> None:
    rerun_cli = Path(sys.executable).with_name("rerun")
    verify = subprocess.run(
        [str(rerun_cli), "rrd", "verify", str(recording)], capture_output=True, text=True
    )
    assert verify.returncode == 0, verify.stderr
    reader = RrdReader(recording)
    assert len(reader.recordings()) == 1
    assert len(reader.blueprints()) == 1  # the layout declared in code travels with the file


def test_entities_vehicles_and_time_range_match_the_lake(recording: Path, smoke_lake: Path) -> None:
    chunks = read_rrd(recording)
    with connect(smoke_lake) as con:
        vehicles, t0, t1 = con.execute(
            f"select count(distinct veh), min(t), max(t) from steps where {WHERE}", list(KEY)
        ).fetchone()
    for path in ("/ring", "/ring/lanes", "/ring/lane_changes", "/legend"):
        assert path in chunks, path
    for cls in ("AV", "HV"):
        assert f"/metrics/speed/{cls}" in chunks
    assert not [p for p in chunks if p.startswith("/ring/vehicles/")]  # one entity, see below
    times, positions = temporal(chunks["/ring/vehicles"], "Points2D:positions")
    assert min(times) == t0 and max(times) == t1
    assert len(times) == round(t1 - t0) + 1  # every step of the episode, none invented
    assert {len(p) for p in positions} == {vehicles}  # every vehicle at every step


def test_vehicle_positions_are_the_lakes(recording: Path, smoke_lake: Path) -> None:
    """Instance `veh` of `ring/vehicles` is vehicle `veh`: its positions are the lake's rows."""
    chunks = read_rrd(recording)
    with connect(smoke_lake) as con:
        lake = con.execute(
            f"select t, x_m, y_m, cls from steps where {WHERE} and veh = 7 order by t", list(KEY)
        ).fetchnumpy()
    times, positions = temporal(chunks["/ring/vehicles"], "Points2D:positions")
    assert times == lake["t"].tolist()
    xy = np.array([p[7] for p in positions], dtype=np.float32)
    np.testing.assert_array_equal(xy, np.column_stack([lake["x_m"], lake["y_m"]]))
    static = next(b for s, b in chunks["/ring/vehicles"] if s)
    label = static.column("Points2D:labels").to_pylist()[0][7]
    assert label == f"{lake['cls'][0]} 7"


def test_lanes_are_the_networks_centre_lines(recording: Path, smoke_lake: Path) -> None:
    """Each lane strip runs at the radius the lake's vehicles in that lane drive at."""
    lanes = next(b for s, b in read_rrd(recording)["/ring/lanes"] if s)
    strips = lanes.column("LineStrips2D:strips").to_pylist()[0]
    assert len(strips) == 3
    with connect(smoke_lake) as con:
        radius = dict(
            con.execute(
                "select lane, avg(sqrt(x_m * x_m + y_m * y_m)) from steps group by lane"
            ).fetchall()
        )
    for lane, strip in enumerate(strips):
        r = np.hypot(*np.array(strip).T)
        assert np.allclose(r, radius[lane], atol=0.05), lane  # [m]
        assert strip[0] == strip[-1]  # closed around the ring


def test_lane_changes_are_marked_where_and_while_they_happened(
    recording: Path, smoke_lake: Path
) -> None:
    from viz.replay import LANE_CHANGE_MARK_S

    with connect(smoke_lake) as con:
        events = con.execute(
            f"select t, x_m, y_m from steps where {WHERE} and lane_change != 0", list(KEY)
        ).fetchall()
        t_max = con.execute(f"select max(t) from steps where {WHERE}", list(KEY)).fetchone()[0]
    assert events, "the smoke scenario should have lane changes"
    times, marks = temporal(read_rrd(recording)["/ring/lane_changes"], "Points2D:positions")
    at = dict(zip(times, marks, strict=True))
    for t, x, y in events:
        for held in np.arange(t, t + LANE_CHANGE_MARK_S):
            if held <= t_max:
                assert [x, y] in [[np.float32(a), np.float32(b)] for a, b in at[held]]
        after = t + LANE_CHANGE_MARK_S
        if after <= t_max:
            others = [e for e in events if after - LANE_CHANGE_MARK_S < e[0] <= after]
            assert len(at[after]) == len(others)


def test_metric_series_come_from_sql(recording: Path, smoke_lake: Path) -> None:
    chunks = read_rrd(recording)
    with connect(smoke_lake) as con:
        m = con.execute(
            f"select t, m from spatial_org() where {WHERE} order by t", list(KEY)
        ).fetchnumpy()
        members = con.execute(
            f"select count(*) from platoon_members() where {WHERE}", list(KEY)
        ).fetchall()[0][0]
    times, values = temporal(chunks["/metrics/organisation/M"], "Scalars:scalars")
    assert times == m["t"].tolist()
    got = np.array([v[0] for v in values])
    np.testing.assert_allclose(got, np.ma.filled(m["m"].astype(float), np.nan))
    assert {"/metrics/organisation/H", "/metrics/organisation/B"} <= set(chunks)
    _, marks = temporal(chunks["/ring/platoons"], "Points2D:positions")
    assert sum(len(m) for m in marks) == members


def test_unknown_episode_names_what_exists(smoke_lake: Path, tmp_path: Path) -> None:
    result = run_cli(
        "viz", "replay", "--lake", str(smoke_lake), "--run", "smoke", "--phase", "baseline",
        "--scenario", "d99_av10", "--out", str(tmp_path / "x.rrd"), check=False,
    )  # fmt: skip
    assert result.returncode != 0
    assert "baseline d25_av50 episodes 0..1" in result.stderr
    assert not (tmp_path / "x.rrd").exists()


def _colors(chunks: dict) -> dict[str, list[tuple[int, int, int]]]:
    """entity -> every colour it is drawn with (static and temporal), as RGB."""
    out = {}
    for path, entries in chunks.items():
        found = set()
        for _, batch in entries:
            for name in batch.schema.names:
                if name.endswith(":colors"):
                    for value in batch.column(name).to_pylist():
                        for packed in value or []:  # RGBA packed as 0xRRGGBBAA
                            found.add((packed >> 24 & 255, packed >> 16 & 255, packed >> 8 & 255))
        if found:
            out[path] = sorted(found)
    return out


def _luminance(rgb: tuple[int, int, int]) -> float:
    """WCAG relative luminance of an sRGB colour."""
    c = np.array(rgb) / 255.0
    lin = np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)
    return float(lin @ [0.2126, 0.7152, 0.0722])


def _contrast(a: tuple[int, int, int], b: tuple[int, int, int]) -> float:
    hi, lo = sorted((_luminance(a), _luminance(b)), reverse=True)
    return (hi + 0.05) / (lo + 0.05)


VIEWER_BACKGROUNDS = {"dark": (13, 16, 17), "light": (255, 255, 255)}  # Rerun's two themes


def test_every_colour_reads_on_both_viewer_themes(recording: Path) -> None:
    colors = _colors(read_rrd(recording))
    assert "/metrics/organisation/M" in colors  # the series once drawn white
    for path, rgbs in colors.items():
        for rgb in rgbs:
            for theme, background in VIEWER_BACKGROUNDS.items():
                assert _contrast(rgb, background) >= 2.0, (path, rgb, theme)


DQN_KEY = ("moving", "eval", "d25_av50", 0)


@pytest.fixture(scope="module")
def moving_lake(smoke_lake: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The smoke lake plus a run `moving`: d25_av50's trained network with its output biased
    towards changing lane, evaluated greedily. With the unsafe changes masked, the smoke
    training's own greedy policy keeps its lane throughout; this one changes lane wherever SUMO
    allows it, so its replay has lane-change decisions to draw."""
    lake = tmp_path_factory.mktemp("moving") / "lake"
    shutil.copytree(smoke_lake, lake)
    common = ("--profile", "smoke", "--run", "moving", "--lake", str(lake), "--workers", "1")
    run_cli("ringlake", "collect", *common, "--scenarios", "d25_av50", "--phases", "train")
    path = lake / "checkpoints/run=moving/scenario=d25_av50/episode-00003.pt"
    state = torch.load(path, weights_only=False)
    bias = next(k for k in reversed(list(state["online"])) if k.endswith("bias"))
    state["online"][bias] += torch.tensor([0.0, 50.0, 50.0])
    torch.save(state, path)
    digest_path(path).write_text(file_sha256(path) + "\n")  # an edit made on purpose
    run_cli("ringlake", "collect", *common, "--scenarios", "d25_av50", "--phases", "eval")
    return lake


@pytest.fixture(scope="module")
def dqn_recording(moving_lake: Path, tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, str]:
    out = tmp_path_factory.mktemp("replay") / "eval.rrd"
    run, phase, scenario, episode = DQN_KEY
    result = run_cli(
        "viz", "replay", "--lake", str(moving_lake), "--run", run, "--phase", phase,
        "--scenario", scenario, "--episode", str(episode), "--out", str(out),
    )  # fmt: skip
    return out, result.stdout


def test_dqn_replay_has_every_avs_q_values_at_its_decisions(
    dqn_recording: tuple[Path, str], moving_lake: Path
) -> None:
    path, stdout = dqn_recording
    chunks = read_rrd(path)
    key = DQN_KEY
    with connect(moving_lake) as con:
        # the last row's action is keep by convention (never carried out): no decision
        decisions = con.execute(
            f"select veh, t, action from steps where {WHERE} and action is not null "
            f"and t < (select max(t) from steps where {WHERE}) order by veh, t",
            list(key) * 2,
        ).fetchall()
    by_av: dict[int, list[tuple[float, int]]] = defaultdict(list)
    for veh, t, action in decisions:
        by_av[veh].append((t, action))
    assert {p for p in chunks if p.startswith("/q/")} == {
        f"/q/{v}/{a}" for v in by_av for a in ("keep", "left", "right")
    }
    agree = total = 0
    for veh, rows in by_av.items():
        q = {}
        for action in ("keep", "left", "right"):
            times, values = temporal(chunks[f"/q/{veh}/{action}"], "Scalars:scalars")
            assert times == [t for t, _ in rows], (veh, action)
            q[action] = np.array([v[0] for v in values])
        stacked = np.column_stack([q["keep"], q["left"], q["right"]])
        greedy = np.where(np.isnan(stacked), -np.inf, stacked).argmax(axis=1)
        agree += int((greedy == [a for _, a in rows]).sum())
        total += len(rows)
    # the states are rebuilt from float32 rows (the simulation's were float64): a near-tie
    # could flip, so allow one decision in a thousand
    assert agree >= 0.999 * total, (agree, total)
    assert "the greedy action is the recorded one in" in stdout


def test_dqn_replay_marks_each_lane_change_decision_with_an_arrow(
    dqn_recording: tuple[Path, str], moving_lake: Path
) -> None:
    path, _ = dqn_recording
    key = DQN_KEY
    with connect(moving_lake) as con:
        moves = con.execute(
            f"select t, x_m, y_m, action from steps where {WHERE} and action in (1, 2)",
            list(key),
        ).fetchall()
    assert len(moves) >= 10, "the biased policy changes lane wherever it can"
    times, arrows = temporal(read_rrd(path)["/ring/decisions"], "Arrows2D:origins")
    at = dict(zip(times, arrows, strict=True))
    assert sum(len(a) for a in arrows) == len(moves)
    _, vectors = temporal(read_rrd(path)["/ring/decisions"], "Arrows2D:vectors")
    towards = dict(zip(times, vectors, strict=True))
    for t, x, y, action in moves:
        origins = [[np.float32(a), np.float32(b)] for a, b in at[t]]
        assert [np.float32(x), np.float32(y)] in origins
        # left is towards the ring's centre (vehicles drive counter-clockwise), right away
        dx, dy = towards[t][origins.index([np.float32(x), np.float32(y)])]
        inward = -(dx * x + dy * y)  # the ring is centred within a few metres of the origin
        assert (inward > 0) == (action == 1), (t, x, y, action)
    # the moving AV's label at that step gives its Q-values and the choice
    times, labels = temporal(read_rrd(path)["/ring/vehicles"], "Points2D:labels")
    by_time = dict(zip(times, labels, strict=True))
    with connect(moving_lake) as con:
        asked = con.execute(
            f"select t, veh, action from steps where {WHERE} and action in (1, 2)", list(key)
        ).fetchall()
    for t, veh, action in asked:
        label = by_time[t][veh]
        assert label.startswith(f"AV {veh}: keep ") and label.endswith(
            "-> " + ("left" if action == 1 else "right")
        ), label


def test_baseline_replay_says_why_it_has_no_q_values(recording: Path) -> None:
    chunks = read_rrd(recording)
    assert not [p for p in chunks if p.startswith("/q/")]
    legend = next(b for s, b in chunks["/legend"] if s).column("TextDocument:text")[0][0].as_py()
    assert "`episodes.checkpoint`" in legend
