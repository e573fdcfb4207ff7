-- config: per run, every profile value a metric needs, read from the run's profile snapshot
-- (runs/run=<run>/run.json), so that no metric hard-codes the ring it measures or the loading
-- period it leaves out (`sim.loading_s`: metrics whose `from_s` is null start there). (The
-- step length is also on every episodes record; reading it here spares the per-row queries a
-- join on four keys.) A table, built when the catalog is: the runs view reads every run.json
-- at each reference, and most relations reference config several times.
create or replace table config as
with profiles as (
    select
        run,
        profile
    from runs
),

final as (
    select
        run,
        cast(profile -> 'ring' ->> 'length_m' as double) as ring_m,
        cast(profile -> 'ring' ->> 'lanes' as integer) as lanes,
        cast(profile -> 'sim' ->> 'step_s' as double) as step_s,
        cast(profile -> 'sim' ->> 'loading_s' as double) as loading_s,
        cast(profile -> 'vehicles' ->> 'length_m' as double) as veh_length_m,
        cast(profile -> 'vehicles' ->> 'min_gap_m' as double) as min_gap_m,
        cast(profile -> 'train' ->> 'warmup_episodes' as integer) as warmup_episodes
    from profiles
)

select * from final
