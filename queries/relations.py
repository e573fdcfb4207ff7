"""Calling the catalog's relations from Python, with parameters bound, never formatted in."""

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
    "policy_check",
    "policy_gain_split",
)


def catalog_relations(con: duckdb.DuckDBPyConnection) -> dict[str, tuple[str, list[str]]]:
    """Every relation of the catalog (`catalog_relations`): its kind and parameter names."""
    rows = con.execute("select name, kind, parameters from catalog_relations").fetchall()
    return {name: (kind, list(params)) for name, kind, params in rows}


def relation_sql(
    con: duckdb.DuckDBPyConnection, name: str, params: dict, run: str | None = None
) -> str:
    """`select * from name(p := $p, ...)` for a catalog macro (or `select * from name` for a
    view or table; one row of its struct's fields for a value), restricted to `where run = $run`
    when `run` is given; ValueError on unknown names."""
    relations = catalog_relations(con)
    kind, parameters = relations.get(name, (None, []))
    if kind == "macro":
        unknown = sorted(set(params) - set(parameters))
        if unknown:
            raise ValueError(f"{name}() has no parameter {', '.join(unknown)}; takes {parameters}")
        source = f"{name}({', '.join(f'{p} := ${p}' for p in params)})"
    elif kind == "value" and not params:
        source = f"(select unnest({name}()))"
    elif kind is not None and not params:
        source = name
    else:
        macros = sorted(n for n, (k, _) in relations.items() if k == "macro")
        raise ValueError(f"{name!r} is not a relation of the catalog; macros: {macros}")
    return f"select * from {source}" + (" where run = $run" if run is not None else "")


def fetch(con: duckdb.DuckDBPyConnection, name: str, run: str | None = None, **params) -> pa.Table:
    """The rows of relation `name` called with `params` (of run `run` if given):
    `fetch(con, "platoons", h_s=1.2)`."""
    bound = params | ({"run": run} if run is not None else {})
    return con.sql(relation_sql(con, name, params, run), params=bound or None).to_arrow_table()
