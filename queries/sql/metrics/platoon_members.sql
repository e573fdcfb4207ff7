-- platoon_members: per time step, every AV in one of the paper's constant-time-headway (CTH)
-- platoons (a vehicle of a closed ring around the ring road included), for replays that ring
-- them: the followers and the leaders of the links of `step_features` that `step_stats` counts
-- (`platoon_links` says what "linked" and "gap" mean); the parameters are the same. An
-- AV outside every platoon has no row.
create or replace macro platoon_members(
    h_s := parameter_defaults().h_s,
    d0_m := parameter_defaults().d0_m,
    net_of_min_gap := parameter_defaults().net_of_min_gap
) as table
with links as (
    select
        run,
        phase,
        scenario,
        episode,
        t,
        veh,
        leader
    from step_features(h_s := h_s, d0_m := d0_m, net_of_min_gap := net_of_min_gap)
    where linked
),

final as (
    select distinct
        run,
        phase,
        scenario,
        episode,
        t,
        unnest([veh, leader]) as veh
    from links
)

select * from final
