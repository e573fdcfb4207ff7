-- spatial_org: per time step, the paper's spatial organisation metric M = a1 * B + a2 * H,
-- with B the AV platooning benefit (`platoons`) and H the 2-D Hellinger distance between AVs
-- and HVs over lanes x cells (`hellinger`); the paper's a1 = 0.5, a2 = 1. The platoon and
-- Hellinger parameters pass through with the same defaults.
create or replace macro spatial_org(
    a1 := 0.5,
    a2 := 1.0,
    h_s := 1.0,
    d0_m := 1.0,
    net_of_min_gap := true,
    cells := 10
) as table
with benefit as (
    select *
    from platoons(h_s := h_s, d0_m := d0_m, net_of_min_gap := net_of_min_gap)
),

distance as (
    select *
    from hellinger(cells := cells)
),

final as (
    select
        b.run,
        b.phase,
        b.scenario,
        b.episode,
        b.t,
        b.b,
        d.h1,
        d.h2,
        a1 * b.b + a2 * d.h2 as m
    from benefit as b
    inner join distance as d using (run, phase, scenario, episode, t)
)

select * from final
