"""Shared fixtures: a real smoke lake, collected once per test session through the real CLI."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent


def run_cli(*args: str, check: bool = True, cwd: Path | None = None) -> subprocess.CompletedProcess:
    """Run `python -m ...` as a user would, returning the completed process (text output)."""
    result = subprocess.run(
        [sys.executable, "-m", *args], capture_output=True, text=True, cwd=cwd or ROOT
    )
    if check and result.returncode != 0:
        raise AssertionError(
            f"{' '.join(args)} exited {result.returncode}\n{result.stdout}\n{result.stderr}"
        )
    return result


@pytest.fixture(scope="session")
def smoke_collection(
    tmp_path_factory: pytest.TempPathFactory,
) -> tuple[Path, subprocess.CompletedProcess]:
    """The whole smoke profile collected (run name `smoke`) with its catalog, through the real
    CLI with its output captured (stderr is a pipe, not a terminal): the lake and the process."""
    lake = tmp_path_factory.mktemp("smoke") / "lake"
    done = run_cli(
        "ringlake", "collect", "--profile", "smoke", "--lake", str(lake), "--workers", "2"
    )
    return lake, done


@pytest.fixture(scope="session")
def smoke_lake(smoke_collection: tuple[Path, subprocess.CompletedProcess]) -> Path:
    """A lake holding the whole smoke profile (run name `smoke`), with its catalog."""
    return smoke_collection[0]
