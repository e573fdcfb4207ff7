"""The column dictionary: docs/columns.md is current, and it names what the catalog really has."""

from __future__ import annotations

from pathlib import Path

import pytest
from conftest import ROOT, run_cli

from lake.catalog import connect
from lake.schema import COLUMNS, PARTITION_KEYS, PARTITIONS, RUNS, SCHEMAS, duckdb_type
from viz.columns import column_rows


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

    schema = SCHEMAS["vehicles"].append(pa.field("fleet", pa.string()))
    with pytest.raises(KeyError, match="undocumented \\['fleet'\\]"):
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
