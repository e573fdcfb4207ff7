"""Every command line's misuse: `ringlake` and `python -m collect|lake|queries|viz`, each
subcommand with a misspelt command or option and a bad option value, gives one line on stderr
that names what is allowed, exit code 2, and writes nothing."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import pytest

import collect.__main__
import lake.__main__
import queries.__main__
import ringlake.__main__
import viz.__main__
from lake.layout import catalog_path

MAINS: dict[str, Callable[[list[str]], int | None]] = {
    "ringlake": ringlake.__main__.main,
    "collect": collect.__main__.main,
    "lake": lake.__main__.main,
    "queries": queries.__main__.main,
    "viz": viz.__main__.main,
}
PHASES = "'baseline', 'train', 'eval', 'keep', 'random'"
LAKE = ("--lake", "{lake}")  # the session's smoke lake, for what needs a real one

# (entry point, arguments, what the one line must name)
MISUSES: list[tuple[str, tuple[str, ...], tuple[str, ...]]] = [
    ("ringlake", (), ("a command is needed", "collect, catalog, audit, sql, shell, check")),
    ("ringlake", ("colect",), ("'colect'", "collect, catalog, audit, sql, shell, check")),
    ("ringlake", ("catalog", "--lakee", "x"), ("--lakee", "--lake, --as-of")),
    ("ringlake", ("catalog", "--as-of", "x"), ("--as-of", "'x'")),
    ("ringlake", ("collect", "--workerz", "1"), ("--workerz", "--profile", "--workers")),
    (
        "ringlake",
        ("collect", "--profile", "nope"),
        ("'nope'", "bench, demo, idm, paper, repro, repro_assertive, smoke"),
    ),
    ("ringlake", ("sql", "--max-rows", "0", "select 1"), ("--max-rows", "at least 1")),
    ("ringlake", ("shell", "--bogus"), ("--bogus", "--lake")),
    ("ringlake", ("check", "--hashs"), ("--hashs", "--hashes")),
    ("ringlake", ("summary", "--window", "x"), ("'x'", "'equilibrium', 'loaded'")),
    ("ringlake", ("report", "--bogus"), ("--bogus", "--run", "--idm-run")),
    ("ringlake", ("replay", "--phase", "evl"), ("'evl'", PHASES)),
    ("collect", (), ("a command is needed", "run, verify")),
    ("collect", ("rn",), ("'rn'", "'run', 'verify'")),
    ("collect", ("run", "--workerz", "1"), ("--workerz", "--workers", "--executor")),
    ("collect", ("run", "--executor", "dask"), ("'dask'", "'pool', 'ray'")),
    ("collect", ("run", "--phases", "evl"), ("'evl'", "baseline, train, eval, keep, random")),
    (
        "collect",
        (
            "verify",
            "--run",
            "smoke",
            "--phase",
            "eval",
            "--scenario",
            "d25_av50",
            "--episode",
            "0",
            "--bogus",
        ),
        ("--bogus", "--run, --phase"),
    ),  # fmt: skip
    (
        "collect",
        ("verify", "--run", "smoke", "--phase", "evl", "--scenario", "d25_av50", "--episode", "0"),
        ("'evl'", PHASES),
    ),  # fmt: skip
    ("lake", (), ("a command is needed", "check, catalog, sql, shell")),
    ("lake", ("chek",), ("'chek'", "'check', 'catalog', 'sql', 'shell'")),
    ("lake", ("check", "--hashs"), ("--hashs", "--hashes")),
    ("lake", ("catalog", "--as-off", "1"), ("--as-off", "--as-of")),
    ("lake", ("catalog", "--as-of", "-1"), ("--as-of", "versions start at 0")),
    ("lake", ("sql", "select 1", "--max-rowz", "2"), ("--max-rowz", "--max-rows")),
    ("lake", ("sql", "select * from step", *LAKE), ("step", 'Did you mean "steps"?')),
    ("lake", ("sql", "drop table steps", *LAKE), ("DROP", "allowed: SELECT")),
    ("lake", ("shell", "--x"), ("--x", "--lake")),
    ("queries", (), ("a command is needed", "summary, game")),
    ("queries", ("sumary",), ("'sumary'", "'summary', 'game'")),
    ("queries", ("summary", "--windw", "loaded"), ("--windw", "--window", "--surplus-level")),
    ("queries", ("summary", "--window", "x"), ("'x'", "'equilibrium', 'loaded'")),
    ("queries", ("summary", "--run", "nope", *LAKE), ("'nope'", "runs: smoke")),
    ("queries", ("game", "--rho-hv", "1", "--rho-av", "1", "--lamb", "1"), ("--lamb", "--lam")),
    ("queries", ("game", "--rho-hv", "x", "--rho-av", "1"), ("--rho-hv", "'x'")),
    ("queries", ("game", "--rho-hv", "1", "--rho-av", "1", "--lam", "2"), ("--lam", "[0, 1]")),
    ("viz", (), ("a command is needed", "report, replay, columns")),
    ("viz", ("reprot",), ("'reprot'", "'report', 'replay', 'columns'")),
    ("viz", ("report", "--bogus"), ("--bogus", "--run", "--idm-run", "--episode")),
    ("viz", ("report", "--run", "nope", "--out", "{out}", *LAKE), ("'nope'", "runs: smoke")),
    ("viz", ("report", "--episode", "bad", "--out", "{out}", *LAKE), ("SCENARIO/EPISODE",)),
    ("viz", ("replay", "--phase", "evl"), ("'evl'", PHASES)),
    ("viz", ("replay", "--web-port", "0"), ("--web-port", "1 to 65535")),
    (
        "viz",
        ("replay", "--scenario", "nope", "--out", "{out}/x.rrd", *LAKE),
        ("nope", "committed: baseline d25_av50 episodes 0..1"),
    ),  # fmt: skip
    ("viz", ("columns", "--x"), ("--x", "no options")),
]


@pytest.mark.parametrize(
    "entry, args, names", MISUSES, ids=[f"{e}-{' '.join(a)[:40]}" for e, a, _ in MISUSES]
)
def test_a_misuse_is_one_line_naming_what_is_allowed(
    entry: str,
    args: tuple[str, ...],
    names: tuple[str, ...],
    smoke_lake: Path,
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture,
) -> None:
    work = tmp_path / "work"
    work.mkdir()
    monkeypatch.chdir(work)  # every default path (data/lake, reports/) falls in here
    monkeypatch.setenv("RINGLAKE_LAKE", str(work / "lake"))
    catalog = catalog_path(smoke_lake)
    before = catalog.stat().st_mtime_ns
    argv = [a.format(lake=smoke_lake, out=work / "out") for a in args]
    try:
        code = MAINS[entry](argv)
    except SystemExit as e:  # argparse's exit, and viz's
        code = e.code
    out, err = capsys.readouterr()
    assert code == 2, (out, err)
    assert out == ""
    assert err.count("\n") == 1 and err.startswith("error: "), err
    assert all(name in err for name in names), (names, err)
    assert list(work.iterdir()) == []  # nothing written
    assert catalog.stat().st_mtime_ns == before
