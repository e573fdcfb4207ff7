"""The relations `install` adds to a catalog, as DuckDB's own catalog describes them.

`relations()` installs every relation into a throwaway in-memory catalog over an empty lake (the
lake's own views at their schema, no rows), then reads back from DuckDB what it holds: each
relation's kind and each table macro's parameters (`catalog_relations`) with their defaults
(DuckDB's `EXPORT DATABASE` writes each macro's signature back as SQL: `duckdb_functions()` has
no column for defaults), and the output columns of each with their
types (`DESCRIBE`; a macro's required parameters are bound to NULL, which types nothing). So a
description cannot drift from what the catalog runs; `tests/test_viz_columns.py` checks that a
real lake's catalog has the same columns. The one prose line per relation is the first paragraph
of its `.sql` file's header comment.
"""

from __future__ import annotations

import re
import tempfile
from dataclasses import dataclass
from pathlib import Path

import duckdb

from lake.catalog import view_sql
from queries.install import MANIFEST, SQL_DIR, install, sql_files
from queries.relations import catalog_relations

# the folders of queries/sql/, in the order the dictionary lists them
GROUPS = ("staging", "intermediate", "metrics", "game", "tests", "materialised")


@dataclass(frozen=True)
class Parameter:
    name: str
    default: str | None  # the default as SQL (`250`, `NULL`, `'equilibrium'`); None: required


@dataclass(frozen=True)
class Relation:
    name: str
    kind: str  # "macro", "view", "table" or "value" (`parameter_defaults`)
    group: str  # the folder of its .sql file (GROUPS gives the order)
    parameters: tuple[Parameter, ...]
    columns: tuple[tuple[str, str], ...]  # (name, DuckDB type) in output order
    about: str
    source: str  # its file, relative to the repository root

    @property
    def signature(self) -> str:
        """How it is called: `edie_cells(dx_m := 250, dt_s := 8)`, or the view's name."""
        if self.kind != "macro":
            return self.name
        args = (
            p.name if p.default is None else f"{p.name} := {p.default}" for p in self.parameters
        )
        return f"{self.name}({', '.join(args)})"


def _split_top_level(text: str) -> list[str]:
    """`text` split at the commas outside quotes and parentheses."""
    parts, depth, quote, start = [], 0, None, 0
    for i, ch in enumerate(text):
        if quote:
            quote = None if ch == quote else quote
        elif ch in "'\"":
            quote = ch
        elif ch == "(":
            depth += 1
        elif ch == ")":
            depth -= 1
        elif ch == "," and depth == 0:
            parts.append(text[start:i])
            start = i + 1
    parts.append(text[start:])
    return [p.strip() for p in parts if p.strip()]


def _closing(text: str) -> int:
    """Where the parenthesis open before `text` closes (outside quotes)."""
    depth, quote = 1, None
    for i, ch in enumerate(text):
        if quote:
            quote = None if ch == quote else quote
        elif ch in "'\"":
            quote = ch
        else:
            depth += {"(": 1, ")": -1}.get(ch, 0)
            if depth == 0:
                return i
    raise ValueError(f"no closing parenthesis in {text[:80]!r}")


_MACRO = re.compile(r"CREATE MACRO (?P<name>\w+) ?\(")


def _signatures(con: duckdb.DuckDBPyConnection, tmp: Path) -> dict[str, tuple[Parameter, ...]]:
    """Each table macro's parameters with their defaults, from the signatures DuckDB writes."""
    out = tmp / "export"
    con.execute(f"export database '{out}'")
    found: dict[str, tuple[Parameter, ...]] = {}
    for statement in (out / "schema.sql").read_text().split(";\n"):
        match = _MACRO.match(statement.strip())
        if match is None:
            continue
        rest = statement.strip()[match.end() :]
        params = []
        for part in _split_top_level(rest[: _closing(rest)]):
            name, _, default = (s.strip() for s in part.partition(":="))
            expression = "(" in default and not default.startswith("'")
            if expression:  # `parameter_defaults().h_s`, a list written as casts: its value
                default, kind = con.execute(
                    f"select cast(({default}) as varchar), typeof({default})"
                ).fetchone()
                default = f"'{default}'" if kind == "VARCHAR" else default
            params.append(Parameter(name, default or None))
        found[match["name"]] = tuple(params)
    return found


def _about(path: Path, name: str) -> str:
    """The first paragraph of a relation file's header comment, without its `name:` lead."""
    lines = []
    for line in path.read_text().splitlines():
        if not line.startswith("--"):
            break
        text = line.removeprefix("--").strip()
        if not text:
            break
        lines.append(text)
    return " ".join(lines).removeprefix(f"{name}:").strip()


def _columns(con: duckdb.DuckDBPyConnection, name: str, kind: str, params) -> tuple:
    if kind == "macro":
        required = ", ".join("null" for p in params if p.default is None)
        source = f"{name}({required})"
    elif kind == "value":  # one struct: its fields as columns
        source = f"(select unnest({name}()))"
    else:
        source = name
    return tuple((c, t) for c, t, *_ in con.execute(f"describe select * from {source}").fetchall())


def describe(
    con: duckdb.DuckDBPyConnection, names: list[str], signatures: dict[str, tuple[Parameter, ...]]
) -> list[Relation]:
    """The relations `names` of the catalog `con`, in the manifest's order within each group."""
    catalog = catalog_relations(con)
    files = sql_files()
    root = SQL_DIR.parent.parent
    order = {name: i for i, name in enumerate(MANIFEST)}
    out = []
    for name in names:
        kind, listed = catalog[name]
        path = files[name]
        params = signatures.get(name, ())
        if kind == "macro" and listed != [p.name for p in params]:
            raise ValueError(f"{name}: its exported signature is not what duckdb_functions lists")
        out.append(
            Relation(
                name=name,
                kind=kind,
                group=path.parent.name,
                parameters=params,
                columns=_columns(con, name, kind, params),
                about=_about(path, name),
                source=str(path.relative_to(root)),
            )
        )
    groups = list(GROUPS) + sorted({r.group for r in out} - set(GROUPS))  # a new folder: last
    return sorted(out, key=lambda r: (groups.index(r.group), order.get(r.name, len(order)), r.name))


def relations() -> list[Relation]:
    """Every relation `install` adds, installed into an in-memory catalog of an empty lake."""
    with tempfile.TemporaryDirectory(prefix="ringlake-dictionary-") as tmp:
        with duckdb.connect() as con:
            for statement in view_sql(Path(tmp) / "lake"):
                con.execute(statement)
            install(con)  # one relation per name of the manifest (tests/test_queries_handbuilt.py)
            return describe(con, list(MANIFEST), _signatures(con, Path(tmp)))
