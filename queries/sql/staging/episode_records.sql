-- episode_records: the lake's `episodes` records (one row per committed episode), read once when
-- the catalog is built: the view reads one Parquet file per episode at every reference (about
-- 20 ms of CPU for 65 episodes, several references per relation), the table none. The catalog
-- is a snapshot of committed episodes, so the table cannot go stale. The partition keys come
-- last in one order (the view's order of them follows the lake's folders).
create or replace table episode_records as
with final as (
    select
        * exclude (run, phase, scenario),
        run,
        phase,
        scenario
    from episodes
)

select * from final
