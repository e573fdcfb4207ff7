"""The paper's measurements as DuckDB SQL over the lake, laid out as a dbt project: one relation
or macro per `.sql` file under `sql/` (`staging/`, `intermediate/`, `metrics/`, `game/`, data
tests in `tests/`),
installed into `catalog.duckdb` by `install` in the order of its manifest; the thin Python that
calls them (`relations`) and tests their statistics (`significance`); the paper's values
(`paper`) and unit factors (`units`), each written once; and the bargaining-game benchmark the
paper compares the DRL results with (`game`; `python -m queries`)."""
