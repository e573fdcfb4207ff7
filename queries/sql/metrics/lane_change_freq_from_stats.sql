-- lane_change_freq_from_stats: per vehicle per episode, the lane changes it completed from from_s
-- on (default: the run's loading period `sim.loading_s`, which the paper leaves out; `config`),
-- from the lane changers of `step_stats`; vehicles that never change lane count 0.
create or replace macro lane_change_freq_from_stats(from_s := null) as table
with changes as (
    select
        l.run,
        l.phase,
        l.scenario,
        l.episode,
        unnest(l.lane_changers) as veh
    from step_stats() as l
    inner join config as c using (run)
    where l.t >= coalesce(from_s, c.loading_s)
),

counted as (
    select
        run,
        phase,
        scenario,
        episode,
        veh,
        count(*) as lane_changes
    from changes
    group by all
),

final as (
    select
        v.run,
        v.phase,
        v.scenario,
        v.episode,
        v.veh,
        v.cls,
        coalesce(c.lane_changes, 0) as lane_changes
    from vehicle_records as v
    left join counted as c using (run, phase, scenario, episode, veh)
)

select * from final
