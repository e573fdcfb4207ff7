-- pareto: per scenario and tolerance tau, whether each class's mean speed under DRL control
-- (phase eval) in the equilibrium window is at least (1 - tau) times its no-control baseline
-- twin's (same run, scenario and seed), and which class falls short.
--
-- Each eval episode that reaches equilibrium contributes its window [eq_t_s, eq_t_s + window_s)
-- (cut at the episode's end); its baseline twin is sampled over the same window when
-- twin_window = 'eval' (the default: a paired comparison over the same stretch of simulated
-- time, defined even when the baseline never settles), or over the twin's own window when
-- twin_window = 'own' (twins that never settle then drop out): `pareto_windows`. A class's
-- mean speed pools the vehicle-timesteps of all sampled episodes of the scenario. Speeds and
-- verdicts are null when no episode of the scenario can be sampled; short_of lists the failing
-- classes ('AV', 'HV', 'AV,HV'), null when the scenario is Pareto-efficient.
create or replace macro pareto(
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
),

class_speeds as (
    -- pooled over vehicle-timesteps, from each step's class speed sums and counts (kept by
    -- `dispersion`), so that no window reads steps
    select
        s.run,
        s.scenario,
        sum(s.av_speed_sum_mps) filter (where s.phase = 'eval')
        / nullif(sum(s.n_av) filter (where s.phase = 'eval'), 0) as av_eval_mps,
        sum(s.av_speed_sum_mps) filter (where s.phase = 'baseline')
        / nullif(sum(s.n_av) filter (where s.phase = 'baseline'), 0) as av_baseline_mps,
        sum(s.hv_speed_sum_mps) filter (where s.phase = 'eval')
        / nullif(sum(s.n_hv) filter (where s.phase = 'eval'), 0) as hv_eval_mps,
        sum(s.hv_speed_sum_mps) filter (where s.phase = 'baseline')
        / nullif(sum(s.n_hv) filter (where s.phase = 'baseline'), 0) as hv_baseline_mps
    from step_counts as s
    inner join windows as w using (run, phase, scenario, episode)
    where
        w.sampled
        and s.phase in ('eval', 'baseline')
        and s.t >= w.start_s
        and s.t < w.end_s
    group by all
),

scenarios as (
    select
        run,
        scenario,
        count(*) as n_eval_episodes,
        count(*) filter (where sampled) as n_episodes
    from windows
    where phase = 'eval'
    group by all
),

tolerances as (
    select cast(unnest(taus) as double) as tau
),

verdicts as (
    select
        c.run,
        c.scenario,
        t.tau,
        c.n_eval_episodes,
        c.n_episodes,
        v.av_eval_mps,
        v.av_baseline_mps,
        v.hv_eval_mps,
        v.hv_baseline_mps,
        v.av_eval_mps >= (1 - t.tau) * v.av_baseline_mps as av_ok,
        v.hv_eval_mps >= (1 - t.tau) * v.hv_baseline_mps as hv_ok
    from scenarios as c
    cross join tolerances as t
    left join class_speeds as v using (run, scenario)
),

final as (
    select
        run,
        'eval' as phase,
        scenario,
        tau,
        n_eval_episodes,
        n_episodes,
        av_eval_mps,
        av_baseline_mps,
        av_eval_mps / av_baseline_mps as av_ratio,
        hv_eval_mps,
        hv_baseline_mps,
        hv_eval_mps / hv_baseline_mps as hv_ratio,
        av_ok,
        hv_ok,
        av_ok and hv_ok as pareto_efficient,
        nullif(concat_ws(',', case when not av_ok then 'AV' end, case when not hv_ok then 'HV' end), '')
            as short_of
    from verdicts
)

select * from final
