"""The lake: Arrow schemas (the contract), atomic per-episode writes, checks and the DuckDB catalog.

Nothing here imports the rest of ringlake; collect writes through `lake.writer`, queries and viz
read through `lake.catalog`.
"""
