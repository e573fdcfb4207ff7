-- lane_change_summary: per run, phase, scenario and class (AV, HV, ALL), the distribution of
-- lane changes per vehicle per episode (`lane_change_freq`) over all the scenario's episodes:
-- mean, standard deviation and quantiles. A summary across episodes, so it has no `episode`.
create or replace macro lane_change_summary(from_s := null) as table
with freq as (
    select *
    from lane_change_freq(from_s := from_s)
),

final as (
    select
        run,
        phase,
        scenario,
        coalesce(cls, 'ALL') as cls,
        count(distinct episode) as n_episodes,
        count(*) as n_vehicles,
        avg(lane_changes) as mean,
        -- an ordered list: the rows come in the order DuckDB's threads deliver them
        list_stddev_samp(list(lane_changes order by episode, veh)) as std,
        min(lane_changes) as min,
        quantile_cont(lane_changes, 0.25) as q25,
        quantile_cont(lane_changes, 0.5) as median,
        quantile_cont(lane_changes, 0.75) as q75,
        max(lane_changes) as max
    from freq
    group by grouping sets ((run, phase, scenario, cls), (run, phase, scenario))
)

select * from final
