"""Training and evaluation through the real CLI, SUMO and lake (smoke sizes)."""

from __future__ import annotations

import os
import random
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pyarrow as pa
import pyarrow.parquet as pq
from conftest import ROOT, run_cli

from collect.checkpoint import checkpoints
from collect.profile import load_profile
from collect.seeds import eval_seed, train_seed
from lake import delta
from lake.catalog import connect
from lake.check import check_lake
from lake.writer import episode_files, episode_record

SMOKE = load_profile("smoke")


POLICIES = ("train", "eval", "keep", "random", "seek")  # the phases whose AVs act from t = 100 s


def test_train_and_eval_partitions_have_actions_for_avs_only(smoke_lake: Path) -> None:
    with connect(smoke_lake) as con:
        phases = {r[0] for r in con.execute("select distinct phase from episodes").fetchall()}
        assert phases == {"baseline", "train", "eval", "keep", "random", "seek"}
        counts = con.execute(
            "select phase, cls, t >= 100 as controlled, count(*), count(action), count(reward), "
            "min(action), max(action) "
            "from steps where phase != 'baseline' group by all order by all"
        ).fetchall()
    by_key = {(p, c, ctl): rest for p, c, ctl, *rest in counts}
    assert by_key[("keep", "AV", True)][3:] == [0, 0]  # keep never asks
    for phase in POLICIES:
        n, n_action, n_reward, lo, hi = by_key[(phase, "AV", True)]
        assert n > 0 and n_action == n_reward == n and 0 <= lo and hi <= 2
        for cls, controlled in (("AV", False), ("HV", True), ("HV", False)):
            n, n_action, n_reward, *_ = by_key[(phase, cls, controlled)]
            assert n > 0 and n_action == n_reward == 0


def test_dqn_avs_change_lane_only_as_their_action_says(smoke_lake: Path) -> None:
    with connect(smoke_lake) as con:
        wrong = con.execute(
            """
            select s.phase, s.scenario, s.episode, s.t, s.veh, s.lane_change, p.action
            from steps s
            join steps p
              on p.run = s.run and p.phase = s.phase and p.scenario = s.scenario
             and p.episode = s.episode and p.veh = s.veh and p.t = s.t - 1
            where s.phase in ('train', 'eval', 'keep', 'random') and s.cls = 'AV'
              and p.t >= 100
              and s.lane_change != 0
              and not ((s.lane_change = 1 and p.action = 1)
                    or (s.lane_change = -1 and p.action = 2))
            """
        ).fetchall()
        changes = con.execute(
            "select count(*) from steps where phase = 'train' and cls = 'AV' and t > 100 "
            "and lane_change != 0"
        ).fetchone()[0]
        random_changes = con.execute(
            "select count(*) from steps where phase = 'random' and cls = 'AV' and t > 100 "
            "and lane_change != 0"
        ).fetchone()[0]
    assert changes > 0 and random_changes > 0  # exploration and random do change lanes
    assert wrong == []


def test_episode_records_carry_learning_figures(smoke_lake: Path) -> None:
    with connect(smoke_lake) as con:
        rows = con.execute(
            "select phase, scenario, episode, seed, total_reward, mean_loss, epsilon, "
            "learning_rate, checkpoint from episodes where phase != 'baseline' order by all"
        ).fetchall()
    train = [r for r in rows if r[0] == "train"]
    evals = [r for r in rows if r[0] == "eval"]
    assert len(train) == 2 * SMOKE.train.episodes and len(evals) == 2 * SMOKE.eval.episodes
    for _, _, episode, seed, reward, loss, eps, lr, _ in train:
        assert seed == train_seed(SMOKE, episode) and reward is not None
        if episode < SMOKE.train.warmup_episodes:
            assert eps == 1.0 and loss is None and lr is None
        else:
            assert loss is not None and 0.0 < eps < 1.0
            cfg = SMOKE.dqn  # decayed once per lr_decay_every_episodes episodes
            assert lr == 1e-3 * cfg.lr_decay ** (episode // cfg.lr_decay_every_episodes)
    for _, scenario, episode, seed, reward, _, eps, _, checkpoint in evals:
        assert seed == eval_seed(SMOKE, episode) and eps == 0.0 and reward is not None
        assert checkpoint == f"checkpoints/run=smoke/scenario={scenario}/episode-00003.pt"
        assert (smoke_lake / checkpoint).exists()
    comparators = [r for r in rows if r[0] in ("keep", "random")]
    assert len(comparators) == 2 * 2 * SMOKE.eval.episodes
    for _, _, episode, seed, reward, loss, eps, lr, checkpoint in comparators:
        assert seed == eval_seed(SMOKE, episode) and reward is not None
        assert loss is eps is lr is checkpoint is None


def test_comparator_total_reward_is_the_sum_of_their_av_rewards(smoke_lake: Path) -> None:
    with connect(smoke_lake) as con:
        rows = con.execute(
            "select e.phase, e.total_reward, sum(s.reward) from episodes e "
            "join steps s using (run, phase, scenario, episode) "
            "where e.phase in ('eval', 'keep', 'random') group by all"
        ).fetchall()
    assert len(rows) == 3 * 2 * SMOKE.eval.episodes
    for _, total, summed in rows:  # the steps' float32 rewards summed against float64
        assert abs(total - summed) <= 1e-5 * abs(total)


def test_evaluation_seeds_equal_the_baselines_and_differ_from_training(smoke_lake: Path) -> None:
    with connect(smoke_lake) as con:
        query = "select phase, list(distinct seed order by seed) from episodes group by phase"
        seeds = dict(con.execute(query).fetchall())
    assert seeds["eval"] == seeds["baseline"] == seeds["keep"] == seeds["random"]
    assert not set(seeds["eval"]) & set(seeds["train"])


RESUME_PROFILE = """name = "resume"
scenarios = ["d25_av50"]
phases = ["train", "eval"]
[sim]
sim_s = 130.0
[eval]
episodes = 1
[train]
episodes = 6
warmup_episodes = 1
sim_s = 130.0
[dqn]
batch_size = 16
buffer_size = 2000
target_sync_updates = 20
"""  # 24 AVs x 30 decisions: about 700 transitions an episode, so the buffer wraps


def _episodes(lake: Path) -> dict[tuple[str, int], tuple[str, int, int]]:
    """(phase, episode) -> (steps_sha256, inode, mtime) of every committed episode record."""
    found = {}
    for f in delta.committed_files(lake, "episodes"):
        record = f.path(lake, "episodes")
        stat = record.stat()
        sha = pq.read_table(record)["steps_sha256"][0].as_py()
        found[(f.phase, f.episode)] = (sha, stat.st_ino, stat.st_mtime_ns)
    return found


def test_a_killed_training_resumes_to_the_uninterrupted_hashes(tmp_path: Path) -> None:
    profile = tmp_path / "resume.toml"
    profile.write_text(RESUME_PROFILE)

    def command(lake: Path) -> list[str]:
        return [sys.executable, "-m", "collect", "run", "--profile", str(profile),
                "--lake", str(lake), "--workers", "1"]  # fmt: skip

    whole = tmp_path / "whole"
    subprocess.run(command(whole), cwd=ROOT, check=True, capture_output=True)
    expected = {key: sha for key, (sha, *_) in _episodes(whole).items()}
    assert len(expected) == 6 + 1
    episode_wall = max(
        episode_record(whole, "resume", "train", "d25_av50", e)["wall_s"] for e in range(6)
    )

    lake = tmp_path / "lake"
    rng = random.Random(20250611)
    # two kills at seeded random moments, the first after 1 or 2 committed training episodes,
    # the second after 3 or 4 (at least one more than the first left)
    for planned in (rng.randint(1, 2), rng.randint(3, 4)):
        before = _episodes(lake)
        target = max(planned, len([k for k in before if k[0] == "train"]) + 1)
        proc = subprocess.Popen(command(lake), cwd=ROOT, start_new_session=True,
                                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)  # fmt: skip
        deadline = time.time() + 120
        while len([k for k in _committed(lake) if k[0] == "train"]) < target:
            assert time.time() < deadline and proc.poll() is None, "training ended before the kill"
            time.sleep(0.01)
        time.sleep(rng.uniform(0.0, episode_wall))
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
        after = _episodes(lake)
        assert {k: v for k, v in after.items() if k in before} == before  # nothing rewritten
        assert 0 < len([k for k in after if k[0] == "train"]) < 6
    committed = _episodes(lake)
    out = run_cli(*command(lake)[2:])
    assert f"{len(committed)} already committed" in out.stdout
    final = _episodes(lake)
    assert {k: v for k, v in final.items() if k in committed} == committed  # never rewritten
    assert {key: sha for key, (sha, *_) in final.items()} == expected
    saved = checkpoints(lake, "resume", "d25_av50")
    assert [trained for trained, _ in saved] == [5, 6]  # the latest two
    left = sorted(p.name for p in saved[0][1].parent.iterdir())
    kept = [p.name for _, p in saved]
    assert left == sorted([*kept, *(f"{name}.sha256" for name in kept)])  # no temporary file
    assert check_lake(lake, hashes=True).ok


def _committed(lake: Path) -> list[tuple[str, int]]:
    return [(f.phase, f.episode) for f in delta.committed_files(lake, "episodes")]


def test_verify_re_simulates_committed_episodes(smoke_lake: Path, tmp_path: Path) -> None:
    for phase in ("baseline", "eval", "train", "keep", "random"):
        out = run_cli(
            "collect", "verify", "--lake", str(smoke_lake), "--run", "smoke", "--phase", phase,
            "--scenario", "d70_av75", "--episode", "1",
        )  # fmt: skip
        assert "steps hash matches" in out.stdout
    # a record whose hash does not match what its seed and profile produce is caught
    lake = tmp_path / "lake"
    shutil.copytree(smoke_lake, lake)
    record = episode_files(lake, "smoke", "baseline", "d25_av50", 0)["episodes"]
    table = pq.read_table(record)
    column = table.schema.get_field_index("steps_sha256")
    pq.write_table(table.set_column(column, "steps_sha256", pa.array(["0" * 64])), record)
    args = ["--run", "smoke", "--phase", "baseline", "--scenario", "d25_av50", "--episode", "0"]
    result = run_cli("collect", "verify", "--lake", str(lake), *args, check=False)
    assert result.returncode == 1 and "differs" in result.stderr
    bad = run_cli("collect", "verify", "--lake", str(lake), *args[:4], "--scenario", "d25_av50",
                  "--episode", "7", check=False)  # fmt: skip
    assert bad.returncode == 2 and len(bad.stderr.strip().splitlines()) == 1
    assert "not committed" in bad.stderr
