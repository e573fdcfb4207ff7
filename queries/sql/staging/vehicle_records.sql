-- vehicle_records: the lake's `vehicles` records (one row per vehicle per committed episode),
-- read once when the catalog is built, as `episode_records` for the episodes: the view binds a
-- list of one Parquet file per episode at every reference, the table does not. The partition
-- keys come last in one order (the view's order of them follows the lake's folders).
create or replace table vehicle_records as
with final as (
    select
        * exclude (run, phase, scenario),
        run,
        phase,
        scenario
    from vehicles
)

select * from final
