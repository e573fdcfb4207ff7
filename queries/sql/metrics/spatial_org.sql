-- spatial_org: per time step, the paper's spatial organisation metric M = a1 * B + a2 * H,
-- with B the AV platooning benefit (as in `platoons`) and H the 2-D Hellinger distance between
-- AVs and HVs over lanes x cells (`hellinger`); the paper's a1 = 0.5, a2 = 1. The platoon and
-- Hellinger parameters pass through with the same defaults; both parts come from `step_stats`.
create or replace macro spatial_org(
    a1 := parameter_defaults().a1,
    a2 := parameter_defaults().a2,
    h_s := parameter_defaults().h_s,
    d0_m := parameter_defaults().d0_m,
    net_of_min_gap := parameter_defaults().net_of_min_gap,
    cells := parameter_defaults().cells
) as table
with final as (
    select
        run,
        phase,
        scenario,
        episode,
        t,
        (n_av_in_platoons - n_platoons) / nullif(n_av, 0) as b,
        h1,
        h2,
        a1 * (n_av_in_platoons - n_platoons) / nullif(n_av, 0) + a2 * h2 as m
    from step_stats(h_s := h_s, d0_m := d0_m, net_of_min_gap := net_of_min_gap, cells := cells)
)

select * from final
