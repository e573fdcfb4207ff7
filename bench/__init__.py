"""`make bench`: speed and size figures, each against a reference measured in the same run,
recorded in `reports/bench.json` (`bench.record`). Timing lives here, outside the production
loops: `bench.collector` (the collector against SUMO's own FCD output), `bench.training`
(training and evaluation speed, and where a training step's time goes), `bench.ray` (the sweep
with 2 workers against 1, a two-node Ray cluster against the pool), `bench.metrics` (the
metric suite against a plain scan), `bench.catalog` (the catalog grown by one run of 10 episodes
against a full rebuild, on the lake's runs copied 4 times and on the lake as it is)."""
