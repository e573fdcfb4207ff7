"""The column dictionary: docs/columns.md is current, and it names what the catalog really has:
the lake's columns and the relations of `queries` with their signatures and columns."""

from __future__ import annotations

from pathlib import Path

import duckdb
import polars as pl
import pytest
from conftest import ROOT, run_cli
from polars.testing import assert_frame_equal

from lake.catalog import connect, view_sql
from lake.growth import STAMP_TABLE
from lake.schema import COLUMNS, PARTITION_KEYS, PARTITIONS, RUNS, SCHEMAS, duckdb_type
from queries.dictionary import describe, relations
from queries.install import sql_files
from queries.relations import catalog_relations
from viz.columns import column_rows, markdown


def test_committed_page_is_current() -> None:
    rendered = run_cli("viz", "columns").stdout
    committed = (ROOT / "docs" / "columns.md").read_text()
    assert committed == rendered, (
        "docs/columns.md is stale: python -m viz columns > docs/columns.md"
    )


def test_every_column_is_documented_once_in_schema_order() -> None:
    for table, schema in (*SCHEMAS.items(), ("runs", RUNS)):
        assert list(COLUMNS[table]) == schema.names, table
        for name, doc in COLUMNS[table].items():
            assert doc.meaning.strip(), (table, name)
            # a unit in the name is the unit in the dictionary
            for suffix, unit in (("_mps", "m/s"), ("_m", "m"), ("_s", "s")):
                if name.endswith(suffix):
                    assert doc.unit == unit, (table, name, doc.unit)
                    break
    assert list(PARTITIONS) == list(PARTITION_KEYS)


def test_an_undocumented_column_is_refused() -> None:
    import pyarrow as pa

    schema = SCHEMAS["vehicles"].append(pa.field("colour", pa.string()))
    with pytest.raises(KeyError, match="undocumented \\['colour'\\]"):
        column_rows(schema, COLUMNS["vehicles"])


def test_catalog_views_have_exactly_the_documented_columns(smoke_lake: Path) -> None:
    with connect(smoke_lake) as con:
        for table, schema in (*SCHEMAS.items(), ("runs", RUNS)):
            described = con.execute(f"describe {table}").fetchall()
            got = [(name, kind) for name, kind, *_ in described]
            normalise = {"TIMESTAMP WITH TIME ZONE": "TIMESTAMPTZ"}
            got = [(n, normalise.get(k, k)) for n, k in got]
            own = [(f.name, duckdb_type(f.type)) for f in schema]
            assert got[: len(own)] == own, table
            # the hive partition folders follow the file's own columns (DuckDB orders them)
            partitions = [] if table == "runs" else [(k, "VARCHAR") for k in PARTITION_KEYS]
            assert sorted(got[len(own) :]) == sorted(partitions), table


def test_the_relations_documented_are_the_real_catalogs(smoke_lake: Path) -> None:
    """The page's relations come from an empty lake's catalog; a collected lake's catalog has
    the same relations, parameters and output columns (names and types)."""
    documented = relations()
    assert documented and len({r.name for r in documented}) == len(documented)
    with duckdb.connect() as con:  # the lake's own relations: its views of an empty lake
        for statement in view_sql(smoke_lake.parent / "no-lake"):
            con.execute(statement)
        con.execute(sql_files()["catalog_relations"].read_text())  # which lists them
        lake_own = set(catalog_relations(con)) - {"catalog_relations"}
    lake_own.add(STAMP_TABLE)  # what a grown catalog was built from: bookkeeping, not a relation
    signatures = {r.name: r.parameters for r in documented}
    with connect(smoke_lake) as con:
        names = [n for n in catalog_relations(con) if n not in lake_own]
        assert sorted(names) == sorted(signatures)  # every relation, and only those
        real = describe(con, names, signatures)  # raises if a macro's parameters differ
    assert [(r.name, r.kind, r.columns) for r in real] == [
        (r.name, r.kind, r.columns) for r in documented
    ]
    page = markdown()
    for r in documented:
        assert f"#### `{r.signature}`" in page
    assert "#### `lane_change_summary(from_s := NULL)`" in page  # called with parentheses


@pytest.mark.parametrize(
    "name, required", [("edie_cells", ""), ("pareto", ""), ("benchmark_cells", "'smoke'")]
)
def test_the_defaults_shown_are_the_ones_duckdb_applies(
    smoke_lake: Path, name: str, required: str
) -> None:
    """Calling a macro with every default spelled out as the page shows it gives the rows of
    calling it without them (floats to 1e-9: DuckDB's parallel sums are not bit-for-bit the same
    from one run of a query to the next)."""
    (relation,) = [r for r in relations() if r.name == name]
    shown = [f"{p.name} := {p.default}" for p in relation.parameters if p.default is not None]
    assert shown
    implicit = f"select * from {name}({required})"
    explicit = f"select * from {name}({', '.join(filter(None, [required, *shown]))})"
    with connect(smoke_lake) as con:
        got = [pl.from_arrow(con.sql(q).to_arrow_table()) for q in (implicit, explicit)]
    keys = [c for c, t in got[0].schema.items() if not t.is_float()]
    order = keys + [c for c in got[0].columns if c not in keys]
    implicit_rows, explicit_rows = (g.sort(order, nulls_last=True) for g in got)
    assert len(implicit_rows) > 0
    assert_frame_equal(implicit_rows, explicit_rows, rel_tol=1e-9, abs_tol=1e-9)
