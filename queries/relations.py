"""Calling the catalog's table macros from Python, with parameters bound, never formatted in."""

from __future__ import annotations

import duckdb
import pyarrow as pa

# The measurements of the paper, in the order a report reads them.
RELATIONS = (
    "edie_cells",
    "lane_change_freq",
    "lane_change_summary",
    "platoons",
    "platoon_links",
    "hellinger",
    "spatial_org",
    "spatial_org_gain",
    "spatial_org_gain_summary",
    "dispersion",
    "equilibrium",
    "pareto",
)


def macro_parameters(con: duckdb.DuckDBPyConnection) -> dict[str, list[str]]:
    """Every table macro of the catalog and its parameter names."""
    rows = con.sql(
        "select function_name, parameters from duckdb_functions() "
        "where function_type = 'table_macro' and database_name = current_database()"
    ).fetchall()
    return {name: list(params) for name, params in rows}


def relation_sql(con: duckdb.DuckDBPyConnection, name: str, params: dict) -> str:
    """`select * from name(p := $p, ...)` for a catalog macro; ValueError on unknown names."""
    macros = macro_parameters(con)
    if name not in macros:
        raise ValueError(f"{name!r} is not a table macro of the catalog; known: {sorted(macros)}")
    unknown = sorted(set(params) - set(macros[name]))
    if unknown:
        raise ValueError(f"{name}() has no parameter {', '.join(unknown)}; it takes {macros[name]}")
    args = ", ".join(f"{p} := ${p}" for p in params)
    return f"select * from {name}({args})"


def fetch(con: duckdb.DuckDBPyConnection, name: str, **params) -> pa.Table:
    """The rows of macro `name` called with `params`: `fetch(con, "platoons", h_s=1.2)`."""
    return con.sql(relation_sql(con, name, params), params=params or None).to_arrow_table()
