"""Every path under a lake, built and parsed here and nowhere else.

```
<lake>/steps/_delta_log/                         the steps table's Delta log
<lake>/steps/run=<run>/phase=<phase>/scenario=<scenario>/episode-<NNNNN>-<token>.parquet
<lake>/vehicles/...                              (same layout, its own Delta log)
<lake>/episodes/...                              (same layout, its own Delta log: the commit point)
<lake>/runs/run=<run>/run.json                   profile snapshot, code version, created_at
<lake>/runs/run=<run>/ring.net.xml               the SUMO network the run drove on
<lake>/runs/run=<run>/writer.lock                held (fcntl) by the collection writing the run
<lake>/runs/run=<run>/tensorboard/scenario=<s>/  TensorBoard events of the training (a view)
<lake>/checkpoints/run=<run>/scenario=<scenario>/episode-<NNNNN>.pt
<lake>/checkpoints/run=<run>/scenario=<scenario>/fleet=<fleet>/episode-<NNNNN>.pt   (with fleets)
<lake>/catalog.duckdb                            DuckDB views pinned to one version of the lake
```

`<token>` names the writer attempt that wrote the file (the three files of one episode share it),
so two writers never write the same path. A file being written is hidden and unique to its
writer: `.<final name>.<token>.inprogress` beside its final name.
"""

from __future__ import annotations

import os
import re
import uuid
from dataclasses import dataclass
from pathlib import Path

TABLES = ("steps", "vehicles", "episodes")
PARTITION_KEYS = ("run", "phase", "scenario")
COMMIT_TABLE = "episodes"  # an episode exists once its episodes record is committed
DELTA_LOG = "_delta_log"
CATALOG_NAME = "catalog.duckdb"
RUN_JSON = "run.json"
NETWORK_FILE = "ring.net.xml"  # the SUMO network a run drove on, beside its run.json
LOCK_NAME = "writer.lock"
TEMP_SUFFIX = ".inprogress"
DEFAULT_LAKE = Path("data/lake")

NAME = re.compile(r"[a-z0-9_]+")  # run, phase and scenario names: one path segment each
_DATA_FILE = re.compile(
    r"run=(?P<run>[a-z0-9_]+)/phase=(?P<phase>[a-z0-9_]+)/scenario=(?P<scenario>[a-z0-9_]+)/"
    r"episode-(?P<episode>\d{5,})-(?P<token>[0-9a-f]{16})\.parquet"
)
_CHECKPOINT = re.compile(r"episode-(\d{5,})\.pt")


def lake_root(path: str | os.PathLike | None = None) -> Path:
    """The lake root: the given path, else $RINGLAKE_LAKE, else data/lake."""
    if path is not None:
        return Path(path)
    env = os.environ.get("RINGLAKE_LAKE")
    return Path(env) if env else DEFAULT_LAKE


# What the libraries under the lake cannot open: delta-rs decodes a `%` followed by two hex
# digits in a path (a lake at "a%20b" is looked for at "a b"), DuckDB ends a database's path at
# `?`, and a control character (a newline) cannot be printed in one line.
_UNSUPPORTED_PATH = re.compile(r"%[0-9A-Fa-f]{2}|\?|[\x00-\x1f\x7f]")


def check_lake_path(lake: Path) -> Path:
    """`lake` if the lake's libraries can open a lake there (spaces, `#`, `%` and non-ASCII
    letters are fine); ValueError naming what is not."""
    m = _UNSUPPORTED_PATH.search(str(lake))
    if m is not None:
        raise ValueError(
            f"--lake {str(lake)!r}: {m[0]!r} cannot be in a lake's path (delta-rs reads `%XX` "
            "as an escape, DuckDB ends a path at `?`, and no control characters); allowed: "
            "any other characters, spaces, `#`, `%` and non-ASCII letters included"
        )
    return lake


def new_token() -> str:
    """A writer attempt's token: 64 random bits, so names never collide across hosts."""
    return uuid.uuid4().hex[:16]


def check_name(what: str, value: str) -> str:
    """`value` if it is a valid run, phase or scenario name; ValueError naming what is allowed."""
    if not NAME.fullmatch(value):
        raise ValueError(f"{what} {value!r}: must be a non-empty name of a-z, 0-9 and _")
    return value


# --- tables ----------------------------------------------------------------------------------


def table_dir(lake: Path, table: str) -> Path:
    return Path(lake) / table


def delta_log_dir(lake: Path, table: str) -> Path:
    return table_dir(lake, table) / DELTA_LOG


def partition_rel(run: str, phase: str, scenario: str) -> str:
    """A partition's folder relative to its table root (Hive style, as Delta names it)."""
    return f"run={run}/phase={phase}/scenario={scenario}"


def partition_values(run: str, phase: str, scenario: str) -> dict[str, str]:
    return {"run": run, "phase": phase, "scenario": scenario}


def partition_dir(lake: Path, table: str, run: str, phase: str, scenario: str) -> Path:
    return table_dir(lake, table) / partition_rel(run, phase, scenario)


def run_tables_dir(lake: Path, table: str, run: str) -> Path:
    return table_dir(lake, table) / f"run={run}"


@dataclass(frozen=True)
class DataFile:
    """One data file of a table: its partition, episode and writer token."""

    run: str
    phase: str
    scenario: str
    episode: int
    token: str

    @property
    def rel(self) -> str:
        """The path relative to the table root (the path in the Delta log)."""
        return (
            f"{partition_rel(self.run, self.phase, self.scenario)}/"
            f"episode-{self.episode:05d}-{self.token}.parquet"
        )

    @property
    def key(self) -> tuple[str, str, str, int]:
        return (self.run, self.phase, self.scenario, self.episode)

    def path(self, lake: Path, table: str) -> Path:
        return table_dir(lake, table) / self.rel

    def lake_rel(self, table: str) -> str:
        """The path relative to the lake root (what the catalog's views name)."""
        return f"{table}/{self.rel}"


def parse_data_file(rel: str) -> DataFile | None:
    """The data file a path names (relative to its table root), or None if it names none."""
    m = _DATA_FILE.fullmatch(rel)
    if m is None:
        return None
    return DataFile(m["run"], m["phase"], m["scenario"], int(m["episode"]), m["token"])


def temp_path(final: Path, token: str) -> Path:
    """The hidden temporary name of `final` for one writer (Delta and readers ignore it)."""
    return final.with_name(f".{final.name}.{token}{TEMP_SUFFIX}")


def is_temp(path: Path) -> bool:
    return path.name.startswith(".") and path.name.endswith(TEMP_SUFFIX)


# --- runs, checkpoints, catalog ---------------------------------------------------------------


def run_dir(lake: Path, run: str) -> Path:
    return Path(lake) / "runs" / f"run={run}"


def run_json_path(lake: Path, run: str) -> Path:
    return run_dir(lake, run) / RUN_JSON


def network_path(lake: Path, run: str) -> Path:
    return run_dir(lake, run) / NETWORK_FILE


def lock_path(lake: Path, run: str) -> Path:
    return run_dir(lake, run) / LOCK_NAME


def tensorboard_dir(lake: Path, run: str, scenario: str) -> Path:
    """The TensorBoard event files of a scenario's training (a view of the lake's training
    records, not part of the lake's contract): `tensorboard --logdir <lake>/runs/run=<run>`."""
    return run_dir(lake, run) / "tensorboard" / f"scenario={scenario}"


def run_json_glob() -> str:
    """The run.json files, relative to the lake root."""
    return f"runs/run=*/{RUN_JSON}"


def checkpoint_dir(lake: Path, run: str, scenario: str, fleet: str | None = None) -> Path:
    """A scenario's checkpoints, or those of one fleet's network where the run has fleets."""
    folder = Path(lake) / "checkpoints" / f"run={run}" / f"scenario={scenario}"
    return folder if fleet is None else folder / f"fleet={fleet}"


def checkpoint_path(
    lake: Path, run: str, scenario: str, trained: int, fleet: str | None = None
) -> Path:
    return checkpoint_dir(lake, run, scenario, fleet) / f"episode-{trained:05d}.pt"


def parse_checkpoint(path: Path) -> int | None:
    """The episodes trained that a checkpoint's name says, or None for another file."""
    m = _CHECKPOINT.fullmatch(path.name)
    return int(m[1]) if m else None


def catalog_path(lake: Path) -> Path:
    return Path(lake) / CATALOG_NAME


def is_lake(lake: Path) -> bool:
    """True where a lake has been started: a table's Delta log or a run record exists."""
    lake = Path(lake)
    return lake.is_dir() and (
        any(delta_log_dir(lake, t).is_dir() for t in TABLES) or (lake / "runs").is_dir()
    )
