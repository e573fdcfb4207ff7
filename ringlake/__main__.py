"""ringlake collect | catalog | audit | sql | shell | check | summary | compare | report | replay
[...]  (`ringlake COMMAND --help` says what each does, its defaults and an example)

`collect` runs `python -m collect run` with the same arguments, then builds the lake's catalog
with the relations of `queries`; `catalog` builds it alone. The other commands pass their
arguments to the package that owns them: `audit` (the physics audit, `collect.audit`) to
`collect`, `sql`, `shell`, `check` to `lake`, `summary` and `compare` (one policy against
others on shared seeds, `queries.run_compare`) to `queries`, `report`, `replay` to `viz`.
"""

from __future__ import annotations

import argparse
import sys
from types import ModuleType

import duckdb

import collect.__main__
import lake.__main__
import queries.__main__
import queries.run_compare
import viz.__main__
from lake.catalog import LakeError
from lake.cli import INTERRUPTED, OneLineParser, interruptible, usage
from lake.delta import LogError
from lake.layout import COMMIT_TABLE, delta_log_dir
from lake.schema import lake_root
from queries.install import grow

# command -> (the module whose `main` runs it and whose `parser()` reads its arguments, the
# arguments put before the user's)
PASS_THROUGH: dict[str, tuple[ModuleType, list[str]]] = {
    "audit": (collect.__main__, ["audit"]),
    "sql": (lake.__main__, ["sql"]),
    "shell": (lake.__main__, ["shell"]),
    "check": (lake.__main__, ["check"]),
    "summary": (queries.__main__, ["summary"]),
    "compare": (queries.run_compare, []),
    "report": (viz.__main__, ["report"]),
    "replay": (viz.__main__, ["replay"]),
}
USAGE_ERROR = 2


def _lake_of(argv: list[str]) -> str | None:
    """The `--lake` argument of a `collect run` command line, if any."""
    parser = argparse.ArgumentParser(add_help=False)
    parser.add_argument("--lake")
    return parser.parse_known_args(argv)[0].lake


def _commits(lake: str | None) -> list[str]:
    """The commits of the lake's episodes table (its log's file names): what a collection adds."""
    folder = delta_log_dir(lake_root(lake), COMMIT_TABLE)
    return sorted(p.name for p in folder.glob("*.json")) if folder.is_dir() else []


def catalog(lake: str | None, as_of: int | None = None, full: bool = False) -> int:
    """(Re)write the lake's catalog: its own views (at table version `as_of`, default the
    latest), then the relations of `queries`, computing only the rows of the episodes committed
    since the last build where it can (a changed profile or code, a retracted episode, `as_of`
    or `full` rebuild it in full); it says which it did."""
    root = lake_root(lake)
    try:
        growth = grow(root, as_of=as_of, full=full)
    except LakeError as e:
        print(f"error: {e}", file=sys.stderr)
        return USAGE_ERROR
    except LogError as e:
        print(f"error: {e}; the catalog was not rebuilt, the lake is untouched", file=sys.stderr)
        return 1
    except (OSError, duckdb.Error) as e:
        reason = e.strerror if isinstance(e, OSError) else str(e).strip().splitlines()[0]
        print(
            f"error: {root}: the catalog was not rebuilt ({reason}); the lake is intact, "
            f"run `ringlake catalog --lake {root}` later",
            file=sys.stderr,
        )
        return 1
    print(f"wrote {growth.path} ({growth})")
    return 0


def catalog_parser() -> OneLineParser:
    """The argument parser of `ringlake catalog`."""
    parser = OneLineParser(
        prog="ringlake catalog",
        **usage(
            "Bring <lake>/catalog.duckdb up to date: the lake's own views (at the latest\n"
            "version, or --as-of), then the relations of queries, computing only the rows of\n"
            "episodes committed since the last build (--full: all; a changed profile or code:\n"
            "all, and it says so). `ringlake collect` does it at its end.",
            "ringlake catalog --lake data/lake",
            "ringlake catalog --lake data/lake --as-of 40",
        ),
    )
    parser.add_argument("--lake", help="lake root (default: $RINGLAKE_LAKE or data/lake)")
    parser.add_argument(
        "--as-of", type=int, help="pin the catalog to this table version (default: latest)"
    )
    parser.add_argument(
        "--full", action="store_true", help="recompute every episode's rows, not only new ones"
    )
    return parser


def parser_of(command: str) -> tuple[OneLineParser, list[str]]:
    """The parser that reads `ringlake COMMAND ...`'s arguments, and the arguments `main` puts
    before them: a command line checked without running it (tests/test_docs_commands.py)."""
    if command == "collect":
        return collect.__main__.parser(), ["run"]
    if command == "catalog":
        return catalog_parser(), []
    module, prefix = PASS_THROUGH[command]
    return module.parser(), prefix


@interruptible
def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    commands = ["collect", "catalog", *PASS_THROUGH]
    if argv[:1] in (["-h"], ["--help"]):
        print(__doc__.strip())
        return 0
    if not argv or argv[0] not in commands:
        given = "a command is needed" if not argv else f"unknown command {argv[0]!r}"
        print(f"error: {given}: one of {', '.join(commands)}", file=sys.stderr)
        return USAGE_ERROR
    command, rest = argv[0], argv[1:]
    if command == "collect":
        before = _commits(_lake_of(rest))
        code = collect.__main__.main(["run", *rest]) or 0
        # a usage error wrote nothing; an interrupted collection is resumed, not catalogued;
        # a refused or failed one that committed nothing (a held lock) leaves the catalog as it was
        if code == USAGE_ERROR or code in INTERRUPTED.values():
            return code
        if code != 0 and _commits(_lake_of(rest)) == before:
            return code
        return catalog(_lake_of(rest)) or code
    if command == "catalog":
        args = catalog_parser().parse_args(rest)
        return catalog(args.lake, args.as_of, args.full)
    module, prefix = PASS_THROUGH[command]
    return module.main([*prefix, *rest]) or 0


if __name__ == "__main__":
    sys.exit(main())
