-- fleet_pareto: the Pareto test of `pareto` per AV fleet: per scenario, tolerance tau and fleet
-- (`vehicles.fleet`), whether the fleet's mean AV speed under DRL control (phase eval) in the
-- sampled windows (`pareto_windows`) is at least (1 - tau) times that of the same vehicles in
-- their baseline twins (a twin has the eval episode's seed, so the same AVs in the same fleets),
-- beside the HVs' verdict of `pareto` (HVs belong to no fleet). `pareto_efficient` is the
-- fleet's and the HVs' together. n_av_rows counts the fleet's AV-timesteps sampled in eval; the
-- fleets' add up to the scenario's. Speeds [m/s] and verdicts are null where `pareto`'s are.
-- A fleet is a per-vehicle grouping, which the per-step relations (`step_stats`, `step_counts`,
-- whose class sums `pareto` reads) sum away: this reads the per-row speeds of `step_features`.
create or replace macro fleet_pareto(
    taus := parameter_defaults().taus,
    twin_window := parameter_defaults().twin_window,
    speed_tol := parameter_defaults().speed_tol,
    spacing_tol := parameter_defaults().spacing_tol,
    hold_s := parameter_defaults().hold_s,
    window_s := parameter_defaults().window_s
) as table
with windows as (
    select *
    from pareto_windows(
        twin_window := twin_window,
        speed_tol := speed_tol,
        spacing_tol := spacing_tol,
        hold_s := hold_s,
        window_s := window_s
    )
    where sampled
),

fleet_rows as (
    select
        s.run,
        s.phase,
        s.scenario,
        v.fleet,
        s.speed_mps
    from step_features() as s
    inner join windows as w using (run, phase, scenario, episode)
    inner join vehicle_fleets as v using (run, phase, scenario, episode, veh)
    where
        s.phase in ('eval', 'baseline')
        and s.cls = 'AV'
        and s.t >= w.start_s
        and s.t < w.end_s
),

fleet_speeds as (
    select
        run,
        scenario,
        fleet,
        count(*) filter (where phase = 'eval') as n_av_rows,
        avg(speed_mps) filter (where phase = 'eval') as fleet_eval_mps,
        avg(speed_mps) filter (where phase = 'baseline') as fleet_baseline_mps
    from fleet_rows
    group by all
),

run_fleets as (
    -- every fleet of every scenario with eval episodes, sampled or not
    select distinct
        e.run,
        e.scenario,
        v.fleet
    from episode_records as e
    inner join vehicle_fleets as v using (run, phase, scenario, episode)
    where e.phase = 'eval' and v.fleet is not null
),

classes as (
    select *
    from pareto(
        taus := taus,
        twin_window := twin_window,
        speed_tol := speed_tol,
        spacing_tol := spacing_tol,
        hold_s := hold_s,
        window_s := window_s
    )
),

final as (
    select
        p.run,
        'eval' as phase,
        p.scenario,
        p.tau,
        f.fleet,
        p.n_eval_episodes,
        p.n_episodes,
        coalesce(s.n_av_rows, 0) as n_av_rows,
        s.fleet_eval_mps,
        s.fleet_baseline_mps,
        s.fleet_eval_mps / s.fleet_baseline_mps as fleet_ratio,
        p.hv_ratio,
        s.fleet_eval_mps >= (1 - p.tau) * s.fleet_baseline_mps as fleet_ok,
        p.hv_ok,
        s.fleet_eval_mps >= (1 - p.tau) * s.fleet_baseline_mps and p.hv_ok as pareto_efficient
    from classes as p
    inner join run_fleets as f using (run, scenario)
    left join fleet_speeds as s using (run, scenario, fleet)
)

select * from final
