-- fleet_speeds: per run, phase, scenario and AV fleet (`vehicles.fleet`), its AVs' speeds from
-- from_s on (default: the run's loading period `sim.loading_s`; `config`): AV-episodes
-- (`n_avs`), AV-timesteps (`n_rows`, rows of steps), and the mean [m/s] over those
-- AV-timesteps. Only AVs: HVs belong to no fleet. The fleets' counts add up to the scenario's
-- AVs and AV rows. A fleet is a per-vehicle grouping, which the per-step relations (`step_stats`)
-- sum away: this reads the per-row speeds of `step_features`.
create or replace macro fleet_speeds(from_s := null) as table
with av_rows as (
    select
        s.run,
        s.phase,
        s.scenario,
        s.episode,
        s.veh,
        v.fleet,
        s.speed_mps
    from step_features() as s
    inner join config as c using (run)
    inner join vehicle_fleets as v using (run, phase, scenario, episode, veh)
    where s.cls = 'AV' and s.t >= coalesce(from_s, c.loading_s)
),

final as (
    select
        run,
        phase,
        scenario,
        fleet,
        count(distinct (episode, veh)) as n_avs,
        count(*) as n_rows,
        avg(speed_mps) as mean_speed_mps
    from av_rows
    group by all
)

select * from final
