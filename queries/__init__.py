"""The paper's measurements as DuckDB SQL over the lake: one `.sql` file per view or table macro
(installed into `catalog.duckdb` by `python -m lake catalog`, in file-name order, so a macro's
file sorts after those it reads), data tests as `test_*` macros that must return no rows, and the
thin Python that calls them (`relations`), tests their statistics (`significance`) and times them
(`bench`); and the bargaining-game benchmark the paper compares the DRL results with (`game`: the
model; `benchmark`: the λ fit and comparisons fed by those relations; `python -m queries`)."""
