-- fleet_lane_changes: per run, phase, scenario and AV fleet (`vehicles.fleet`), the lane changes
-- its AVs completed from from_s on (default: the run's loading period, as `lane_change_freq`,
-- which it sums): episodes, AV-episodes (`n_avs`: each AV once per episode), lane changes in all,
-- and their mean per AV per episode. Only AVs: HVs belong to no fleet (see
-- `lane_change_summary` for the classes). The fleets' n_avs add up to the scenario's AVs.
create or replace macro fleet_lane_changes(from_s := null) as table
with freq as (
    select
        f.run,
        f.phase,
        f.scenario,
        f.episode,
        v.fleet,
        f.lane_changes
    from lane_change_freq(from_s := from_s) as f
    inner join vehicle_fleets as v using (run, phase, scenario, episode, veh)
    where f.cls = 'AV'
),

final as (
    select
        run,
        phase,
        scenario,
        fleet,
        count(distinct episode) as n_episodes,
        count(*) as n_avs,
        cast(sum(lane_changes) as bigint) as lane_changes,
        avg(lane_changes) as lane_changes_per_av
    from freq
    group by all
)

select * from final
