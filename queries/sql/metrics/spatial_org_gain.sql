-- spatial_org_gain: per eval episode and time step, the spatial organisation metric under DRL
-- control minus that of its no-control baseline twin (`twins`: same run, scenario and seed) at the same
-- time step, and the same difference for its parts B and H (2-D).
create or replace macro spatial_org_gain(
    a1 := parameter_defaults().a1,
    a2 := parameter_defaults().a2,
    h_s := parameter_defaults().h_s,
    d0_m := parameter_defaults().d0_m,
    net_of_min_gap := parameter_defaults().net_of_min_gap,
    cells := parameter_defaults().cells
) as table
with metric_eval as (
    -- each phase its own reference to spatial_org, so that each computes its phase only
    select *
    from spatial_org(
        a1 := a1, a2 := a2, h_s := h_s, d0_m := d0_m, net_of_min_gap := net_of_min_gap, cells := cells
    )
    where phase = 'eval'
),

metric_baseline as (
    select *
    from spatial_org(
        a1 := a1, a2 := a2, h_s := h_s, d0_m := d0_m, net_of_min_gap := net_of_min_gap, cells := cells
    )
    where phase = 'baseline'
),

baseline_twins as (
    select
        run,
        scenario,
        episode,
        twin_episode
    from twins
    where phase = 'eval' and twin_run = run and twin_phase = 'baseline'
),

final as (
    select
        ev.run,
        ev.phase,
        ev.scenario,
        ev.episode,
        bl.episode as twin_episode,
        ev.t,
        ev.m as m_eval,
        bl.m as m_baseline,
        ev.m - bl.m as gain,
        ev.b - bl.b as b_gain,
        ev.h2 - bl.h2 as h2_gain
    from metric_eval as ev
    inner join baseline_twins as w
        on w.run = ev.run and w.scenario = ev.scenario and w.episode = ev.episode
    inner join metric_baseline as bl
        on
            bl.run = ev.run
            and bl.scenario = ev.scenario
            and bl.episode = w.twin_episode
            and bl.t = ev.t
)

select * from final
