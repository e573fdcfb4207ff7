"""`--executor ray` on a real two-node Ray cluster on 127.0.0.1: the same lake as the pool's,
also when a worker process is killed in the middle of an episode."""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import pyarrow.parquet as pq
import pytest
from conftest import ROOT, run_cli

from collect.__main__ import main
from collect.profile import load_profile
from lake import delta
from lake.check import check_lake

# Ray reads these when it is imported, and its processes inherit them: every Ray process binds
# to loopback (these machines allow test traffic to 127.0.0.1 only), and reports no usage.
RAY_ENV = {"RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER": "0", "RAY_USAGE_STATS_ENABLED": "0"}
NODE = {"node_ip_address": "127.0.0.1", "num_cpus": 1, "object_store_memory": 80 * 1024**2}


@pytest.fixture(scope="module")
def cluster() -> Iterator[object]:
    """A head node and a second node, one CPU each, as `ray start` would make them."""
    os.environ.update(RAY_ENV)
    from ray.cluster_utils import Cluster

    cluster = Cluster(initialize_head=True, head_node_args=NODE | {"include_dashboard": False})
    try:
        cluster.add_node(**NODE)
        cluster.wait_for_nodes()
        yield cluster
    finally:
        cluster.shutdown()


SMOKE = load_profile("smoke")


def _episodes(lake: Path) -> set[tuple]:
    """(phase, scenario, episode, seed, rows, steps_sha256) of every committed episode, read
    through the episodes table's Delta log (never by globbing its folders)."""
    found = set()
    for f in delta.committed_files(lake, "episodes"):
        row = pq.read_table(f.path(lake, "episodes")).to_pylist()[0]
        found.add((f.phase, f.scenario, f.episode, row["seed"], row["rows"], row["steps_sha256"]))
    return found


def _writer_of(temp: Path) -> int | None:
    """The pid of the process that has `temp` open (the worker writing that episode)."""
    for pid in filter(str.isdigit, os.listdir("/proc")):
        try:
            fds = os.listdir(f"/proc/{pid}/fd")
            if any(os.readlink(f"/proc/{pid}/fd/{fd}") == str(temp) for fd in fds):
                return int(pid)
        except OSError:  # the process ended, or the fd closed, while we looked
            continue
    return None


def _kill_a_worker_mid_episode(lake: Path, proc: subprocess.Popen) -> Path:
    """SIGKILL the worker writing the first baseline or evaluation episode seen in flight."""
    deadline = time.time() + 240
    while time.time() < deadline and proc.poll() is None:
        for phase in ("baseline", "eval"):
            for temp in (lake / "steps" / "run=smoke" / f"phase={phase}").glob("*/*.inprogress"):
                pid = _writer_of(temp.resolve())
                if pid is not None:
                    os.kill(pid, signal.SIGKILL)
                    return temp
        time.sleep(0.02)
    raise AssertionError("no baseline or evaluation episode was seen in flight")


def test_ray_cluster_writes_the_pools_lake_also_after_a_worker_is_killed(
    cluster, smoke_lake: Path, tmp_path: Path
) -> None:
    assert [node.node_ip_address for node in cluster.list_all_nodes()] == ["127.0.0.1"] * 2
    lake = tmp_path / "lake"
    cmd = [sys.executable, "-m", "collect", "run", "--profile", "smoke", "--lake", str(lake),
           "--executor", "ray", "--address", cluster.address]  # fmt: skip
    proc = subprocess.Popen(cmd, cwd=ROOT, start_new_session=True, text=True,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)  # fmt: skip
    try:
        killed = _kill_a_worker_mid_episode(lake, proc)
        out, err = proc.communicate(timeout=300)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    assert proc.returncode == 0, f"{out}\n{err}"
    # the killed episode was redone by Ray's retry: every episode once, nothing left over
    # every phase's episodes, the comparators included: one job per baseline, eval, keep,
    # random and seek episode and one per scenario's training
    untrained = [p for p in SMOKE.phases if p != "train"]
    episodes = (
        len(untrained) * len(SMOKE.scenarios) * SMOKE.eval.episodes
        + len(SMOKE.scenarios) * SMOKE.train.episodes
    )
    jobs = len(untrained) * len(SMOKE.scenarios) * SMOKE.eval.episodes + len(SMOKE.scenarios)
    assert f"{episodes} episode(s) written, 0 already committed" in out
    assert f"ray: {jobs} job(s) on 2 node(s)" in out  # both nodes ran jobs
    # the progress log (stderr is a pipe: lines, not a bar) got the tasks' reports from inside
    # episodes (every 50 simulated s): its first line is the first report's
    assert re.search(r" ep \d+ t=(50|100|150|200)s", err), err[-2000:]
    assert _episodes(lake) == _episodes(smoke_lake)
    report = check_lake(lake, hashes=True)  # the killed writer's temporary file is invisible
    assert report.ok, report.problems
    # resume on the cluster: everything is committed already, and what the killed writer left
    # (its hidden temporary file) is cleared before any job starts
    again = run_cli("collect", "run", "--profile", "smoke", "--lake", str(lake),
                    "--executor", "ray", "--address", cluster.address)  # fmt: skip
    assert f"0 episode(s) written, {episodes} already committed" in again.stdout
    assert not killed.exists()
    report = check_lake(lake, hashes=True)
    assert report.ok and not report.notes, (report.problems, report.notes)


def test_two_actors_on_the_cluster_give_the_pools_lake(cluster, tmp_path: Path) -> None:
    """`train.actors = 2`: the round's actors are Ray tasks; the lake is the pool's."""
    profile = tmp_path / "smoke_k2.toml"
    text = (ROOT / "collect" / "profiles" / "smoke.toml").read_text()
    profile.write_text(text.replace("[train]\n", "[train]\nactors = 2\n"))
    lakes = {"pool": tmp_path / "pool", "ray": tmp_path / "ray"}
    where = {"pool": ["--workers", "1"], "ray": ["--executor", "ray", "--address", cluster.address]}
    for name, lake in lakes.items():
        run_cli("collect", "run", "--profile", str(profile), "--lake", str(lake),
                "--phases", "train", "--scenarios", "d25_av50", *where[name])  # fmt: skip
    ray_lake = _episodes(lakes["ray"])
    assert len(ray_lake) == SMOKE.train.episodes
    assert ray_lake == _episodes(lakes["pool"])


@pytest.mark.parametrize(
    "args, message",
    [
        (["--executor", "ray", "--address", "127.0.0.1:1"], "no Ray cluster there"),
        (["--executor", "ray", "--address", "nowhere"], "expected auto or HOST:PORT"),
        (["--address", "127.0.0.1:1"], "only with --executor ray"),
        (["--executor", "ray", "--address", "127.0.0.1:1", "--workers", "2"], "--workers"),
        (["--executor", "dask"], "invalid choice"),
    ],
)
def test_bad_executor_arguments_are_one_line_and_write_nothing(
    args: list[str], message: str, tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    """Through the CLI's entry point in this process: each is refused before Ray is started."""
    lake = tmp_path / "lake"
    try:
        code = main(["run", "--profile", "smoke", "--lake", str(lake), *args])
    except SystemExit as e:  # argparse's own errors
        code = e.code
    err = capsys.readouterr().err
    assert code == 2
    assert err.count("\n") == 1 and err.startswith("error: ") and message in err, err
    assert not lake.exists()
