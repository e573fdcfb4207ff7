"""What viz reads: relations of the lake's catalog, by name, or a note of what is missing.

Every figure and every replay series comes from a view or table macro installed in
`catalog.duckdb` (the `steps` view, or the `queries/*.sql` relations). A relation that is not
there yet is not an error: the caller gets a `Missing` that says which relation it needed, and
shows that instead of the figure.
"""

from __future__ import annotations

from dataclasses import dataclass

import duckdb


@dataclass(frozen=True)
class Missing:
    """A relation (or the rows it needs) that is not in the lake yet, and why that matters."""

    relation: str
    why: str

    def __str__(self) -> str:
        return f"{self.relation}: {self.why}"


def relations(con: duckdb.DuckDBPyConnection) -> set[str]:
    """Names of the catalog's views, tables and table macros."""
    rows = con.execute(
        "select view_name from duckdb_views() where not internal "
        "union select table_name from duckdb_tables() "
        "union select function_name from duckdb_functions() where function_type = 'table_macro'"
    ).fetchall()
    return {name for (name,) in rows}


def require(con: duckdb.DuckDBPyConnection, *names: str) -> Missing | None:
    """A `Missing` naming the first of `names` that the catalog lacks, else None."""
    have = relations(con)
    for name in names:
        if name not in have:
            return Missing(name, "not installed in the catalog (queries/ has no such relation yet)")
    return None
