"""python -m lake check [--hashes] | catalog [--as-of VERSION] | sql "SELECT ..."
[--format table|csv|json|parquet] [--output FILE] | shell  [--lake PATH]
(sql and shell: [--memory-limit SIZE] [--temp-directory DIR])"""

from __future__ import annotations

import argparse
import functools
import re
import sys
import threading
from collections.abc import Callable
from pathlib import Path
from typing import TypeVar

import duckdb
import pyarrow as pa

from lake.catalog import (
    DEFAULT_MEMORY_LIMIT,
    LakeError,
    RefusedStatement,
    build_catalog,
    check_read_only,
    connect,
    session_temp_directory,
)
from lake.check import check_lake
from lake.cli import Interrupted, OneLineParser, ctrl_c_each_time, interruptible, usage
from lake.delta import LogError
from lake.export import FORMATS, ExportError, check_output, emit
from lake.layout import lake_root

SHELL_HELP = """\
.tables          list the tables and views
.schema NAME     the columns of a table or view
.help            this help
Ctrl-D or .quit  leave
SQL statements end with ';' (read only: SELECT, EXPLAIN, DESCRIBE, SHOW, SUMMARIZE)"""


SQL_HELP = """\
Run one read-only query (SELECT, EXPLAIN, DESCRIBE, SHOW, SUMMARIZE) on the lake's catalog
and print its answer: a box table (default, at most --max-rows rows), or every row as CSV
(RFC 4180: quoted only where needed, CRLF line ends), JSON (an array of row objects) or
Parquet (into --output) for other tools. With --output the file is written whole or not at
all; a bad option or a failing query writes nothing and exits 2. Ctrl-C cancels a running
query at once (exit 130); one beyond --memory-limit spills into --temp-directory."""


def _whole(noun: str, minimum: int, below: str) -> Callable[[str], int]:
    """An argparse type: a whole number (`noun` names it) of at least `minimum`."""

    def parse(value: str) -> int:
        try:
            number = int(value)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{value!r} is not {noun}") from None
        if number < minimum:
            raise argparse.ArgumentTypeError(f"{number}: {below}")
        return number

    return parse


_positive = _whole("a whole number", 1, "must be at least 1")
_version = _whole("a table version", 0, "versions start at 0")

_MEMORY = re.compile(r"(?P<number>\d+(\.\d+)?) ?(?P<unit>[KMGT]i?B|%)", re.IGNORECASE)


def _memory_limit(value: str) -> str:
    """An argparse type: a memory size in DuckDB's form (`8GB`, `512MiB`) or a share of the
    memory DuckDB sees (`50%`)."""
    match = _MEMORY.fullmatch(value.strip())
    allowed = "allowed: a number with KB, MB, GB, TB (or KiB, MiB, GiB, TiB), or 1% to 100%"
    if match is None:
        raise argparse.ArgumentTypeError(f"{value!r} is not a memory size; {allowed}")
    number = float(match["number"])
    if number == 0 or (match["unit"] == "%" and number > 100):
        raise argparse.ArgumentTypeError(f"{value!r}: out of range; {allowed}")
    return value.strip()


def _temp_directory(value: str) -> Path:
    """An argparse type: a folder to spill into, existing or one DuckDB can create (its parent
    exists)."""
    path = Path(value).expanduser().absolute()
    if path.exists() and not path.is_dir():
        raise argparse.ArgumentTypeError(f"{value}: a file, not a folder")
    if not path.exists() and not path.parent.is_dir():
        raise argparse.ArgumentTypeError(
            f"{value}: its parent {path.parent} is not a folder (DuckDB creates the last part only)"
        )
    return path


def _error(message: str, code: int = 2) -> int:
    print(f"error: {message}", file=sys.stderr)
    return code


def _first_line(e: BaseException) -> str:
    """The error's first line, and DuckDB's suggestion if it makes one (`Did you mean "steps"?`)."""
    lines = str(e).strip().splitlines() or [type(e).__name__]
    if len(lines) > 1 and lines[1].startswith("Did you mean"):
        return f"{lines[0]} {lines[1]}"
    return lines[0]


T = TypeVar("T")
_POLL_S = 0.05  # [s] how often the main thread looks up from waiting for DuckDB


def _cancellable(con: duckdb.DuckDBPyConnection, work: Callable[[], T]) -> T:
    """`work()`, which calls DuckDB on `con`, run in a thread of its own and its result. While
    DuckDB computes, the thread that called it is in C code, where Python's signal handlers do
    not run: in a worker, Ctrl-C and SIGTERM reach the main thread at once, which cancels the
    statement (`con.interrupt()`) and raises them when the worker has left DuckDB."""
    outcome: list[tuple[bool, object]] = []
    done = threading.Event()  # not `worker.is_alive()`: see below

    def run() -> None:
        try:
            outcome.append((True, work()))
        except BaseException as e:  # handed to the main thread, which raises it
            outcome.append((False, e))
        finally:
            done.set()

    worker = threading.Thread(target=run, name="duckdb-statement")
    try:
        worker.start()
        while not done.wait(_POLL_S):
            pass
    except KeyboardInterrupt as e:
        # invariant: the worker has left DuckDB before this returns. Closing the connection
        # while it computes is refused, and an interpreter that exits under it aborts (SIGABRT).
        # Python 3.11's `join()` interrupted by a signal marks the thread as ended while it
        # runs (bpo-45274's fix), hence the event.
        cause = e
        while worker.ident is not None and not done.is_set():
            con.interrupt()  # again until it ends: one sent before the statement starts is lost
            try:
                done.wait(_POLL_S)
            except KeyboardInterrupt as later:  # a second Ctrl-C, or SIGTERM during one
                cause = later if isinstance(later, Interrupted) else cause
        raise cause from None
    worker.join()
    ok, value = outcome[0]
    if not ok:
        raise value  # type: ignore[misc]
    return value  # type: ignore[return-value]


def _print_relation(con: duckdb.DuckDBPyConnection, sql: str, max_rows: int) -> None:
    def show() -> None:  # one thread uses the relation: the one that makes it
        check_read_only(con, sql)
        relation = con.sql(sql)
        if relation is not None:
            relation.show(max_rows=max_rows, max_width=200)

    _cancellable(con, show)


def _arrow(con: duckdb.DuckDBPyConnection, sql: str) -> pa.Table | None:
    """The whole answer of a read-only statement, or None if it returns no rows."""
    check_read_only(con, sql)
    relation = con.sql(sql)
    return None if relation is None else relation.to_arrow_table()


def _dot_command(con: duckdb.DuckDBPyConnection, line: str) -> bool:
    """Run a shell dot-command; False to quit."""
    word, _, rest = line.strip().partition(" ")
    if word in (".quit", ".exit"):
        return False
    if word == ".tables":
        names = con.execute(
            "select table_name from information_schema.tables "
            "where table_schema = 'main' order by table_name"
        ).fetchall()
        print("  ".join(n for (n,) in names))
    elif word == ".schema" and rest.strip():
        name = rest.strip().rstrip(";")
        columns = con.execute(
            "select column_name, data_type from information_schema.columns "
            "where table_schema = 'main' and table_name = ? order by ordinal_position",
            [name],
        ).fetchall()
        if not columns:
            print(f"error: no table or view {name!r} (see .tables)")
        for column, kind in columns:
            print(f"{column} {kind}")
    elif word == ".help":
        print(SHELL_HELP)
    else:
        print(f"error: unknown command {word!r}; allowed: .tables, .schema NAME, .help, .quit")
    return True


def _shell(con: duckdb.DuckDBPyConnection, lake: Path) -> int:
    """The prompt, until Ctrl-D or .quit (0); Ctrl-C drops the statement being typed or cancels
    the one running, and gives the prompt back; SIGTERM ends it (Interrupted)."""
    print(f"ringlake SQL on {lake / 'catalog.duckdb'} (read only); .help for help, Ctrl-D quits")
    buffer = ""
    with ctrl_c_each_time():
        while True:
            try:
                line = input("lake> " if not buffer else "  ... ")
                if not buffer and line.strip().startswith("."):
                    if not _cancellable(con, functools.partial(_dot_command, con, line)):
                        return 0
                    continue
                buffer += line + "\n"
                if buffer.strip().endswith(";"):
                    statement, buffer = buffer, ""
                    try:
                        _print_relation(con, statement, 40)
                    except (duckdb.Error, RefusedStatement) as e:
                        print(f"error: {_first_line(e)}")
            except EOFError:
                print()
                return 0
            except Interrupted:
                raise
            except KeyboardInterrupt:
                buffer = ""
                print("\ninterrupted: the statement was cancelled")


def parser() -> OneLineParser:
    """The argument parser of `python -m lake` (`main` runs what it parses)."""
    # --lake before or after the command: `python -m lake --lake L check` = `... check --lake L`
    lake_option = argparse.ArgumentParser(add_help=False)
    lake_option.add_argument(
        "--lake", default=argparse.SUPPRESS, help="lake root (default: $RINGLAKE_LAKE or data/lake)"
    )
    duckdb_options = argparse.ArgumentParser(add_help=False)
    duckdb_options.add_argument(
        "--memory-limit", type=_memory_limit, default=DEFAULT_MEMORY_LIMIT, metavar="SIZE",
        help="DuckDB's memory limit, beyond which a query spills to disk: 8GB, 512MiB, or a "
        "share of the memory DuckDB sees (default %(default)s)",
    )  # fmt: skip
    duckdb_options.add_argument(
        "--temp-directory", type=_temp_directory, metavar="DIR",
        help="where a query beyond the memory limit spills (default: a folder of the session's "
        "own in the system's temporary folder); created if missing, and then removed at the end",
    )  # fmt: skip
    parser = OneLineParser(prog="python -m lake", description=__doc__, parents=[lake_option])
    sub = parser.add_subparsers(dest="command", required=True)
    check = sub.add_parser(
        "check",
        parents=[lake_option],
        help="verify the logs and files",
        **usage(
            """\
Verify the lake: every Delta log readable, every file it names present with its size,
SHA-256, footer, schema and rows; --hashes also reads every page and recomputes each
episode's steps_sha256. Lists every damaged file; exit 0 if none, 1 otherwise.""",
            "ringlake check --lake data/lake --hashes",
        ),
    )
    check.add_argument("--hashes", action="store_true", help="also read every page and hash")
    catalog = sub.add_parser(
        "catalog",
        parents=[lake_option],
        help="(re)write catalog.duckdb",
        **usage(
            """\
(Re)write <lake>/catalog.duckdb with the lake's own views only (the committed episodes'
files, by name), at the latest version or at --as-of; `ringlake catalog` adds the
relations of queries.""",
            "python -m lake catalog --lake data/lake --as-of 12",
        ),
    )
    catalog.add_argument(
        "--as-of", type=_version, help="pin the catalog to this version of the episodes table"
    )
    sql = sub.add_parser(
        "sql",
        parents=[lake_option, duckdb_options],
        help="run one read-only query",
        **usage(
            SQL_HELP,
            'ringlake sql "select scenario, avg(speed_mps) from steps group by all"',
            'ringlake sql --format csv --output pareto.csv "select * from pareto()"',
        ),
    )
    sql.add_argument("query", help="one SQL statement")
    sql.add_argument(
        "--max-rows", type=_positive, default=40, help="rows shown in a table (default 40)"
    )
    sql.add_argument(
        "--format", choices=FORMATS, default="table",
        help="table (default), csv, json, or parquet (needs --output); csv, json and parquet "
        "hold every row",
    )  # fmt: skip
    sql.add_argument("--output", help="write into this file (whole, or not at all) not stdout")
    sub.add_parser(
        "shell",
        parents=[lake_option, duckdb_options],
        help="an interactive read-only SQL prompt",
        **usage(
            "An interactive read-only SQL prompt on the catalog; statements end with ';',\n"
            ".tables, .schema NAME, .help, Ctrl-D quits; Ctrl-C cancels the running statement\n"
            "(or the one being typed) and gives the prompt back.",
            "ringlake shell --lake data/lake",
        ),
    )
    return parser


@interruptible
def main(argv: list[str] | None = None) -> int:
    args = parser().parse_args(argv)
    lake = lake_root(getattr(args, "lake", None))
    if lake.exists() and not lake.is_dir():
        return _error(f"--lake {lake}: a file, not a lake folder")
    output = None
    if args.command == "sql":
        try:  # before the query: bad output options write nothing
            output = check_output(args.format, args.output)
        except ExportError as e:
            return _error(str(e))

    if args.command == "check":
        report = check_lake(lake, hashes=args.hashes)
        if not report.lake:
            return _error(f"{lake}: no lake here (no table and no run)", 1)
        for note in report.notes:
            print(f"note: {note}")
        for problem in report.problems:
            print(f"problem: {problem}")
        verdict = "ok" if report.ok else f"{len(report.problems)} problem(s)"
        print(f"{lake}: {report.episodes} episodes, {report.rows} rows: {verdict}")
        return 0 if report.ok else 1
    if args.command == "catalog":
        try:
            path = build_catalog(lake, as_of=args.as_of)
        except LakeError as e:
            return _error(str(e))
        except LogError as e:
            return _error(f"{e}; the catalog was not rebuilt, the lake is untouched", 1)
        except (OSError, duckdb.Error) as e:
            reason = e.strerror if isinstance(e, OSError) else _first_line(e)
            return _error(f"{lake}: the catalog cannot be written ({reason})", 1)
        print(f"wrote {path} (the lake's own views; `ringlake catalog` adds the relations)")
        return 0
    try:
        con = connect(
            lake,
            sandbox=True,
            memory_limit=args.memory_limit,
            temp_directory=args.temp_directory or session_temp_directory(),
        )
    except FileNotFoundError as e:
        return _error(str(e))
    except duckdb.Error as e:
        return _error(f"{lake}: the catalog does not open ({_first_line(e)})", 1)
    with con:
        if args.command == "sql":
            try:
                if args.format == "table" and output is None:
                    _print_relation(con, args.query, args.max_rows)
                else:
                    table = _cancellable(con, lambda: _arrow(con, args.query))
                    if table is None:
                        return _error("the statement returns no rows to export")
                    emit(table, args.format, output, args.max_rows)
            except (duckdb.Error, RefusedStatement) as e:
                return _error(_first_line(e))
            return 0
        return _shell(con, lake)


if __name__ == "__main__":
    sys.exit(main())
