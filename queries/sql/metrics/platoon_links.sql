-- platoon_links: per time step with at least one link, the AVs in the paper's
-- constant-time-headway (CTH) platoons and the number of platoons (`platoons` adds the steps
-- without links and the shares), from `step_stats` (whose file says how it counts them).
--
-- An AV is linked to its same-lane leader when the leader is an AV and the gap is at most
-- u * h_s + d0_m, u the follower's speed (h_s = h*_AA = 1 s, d0_m = 1 m, the paper's values).
-- A platoon is a maximal chain of linked AVs; a chain that closes around the ring (every
-- vehicle of a lane an AV, every one linked) is one platoon.
--
-- "Gap": with net_of_min_gap (the default) the gap compared is the bumper-to-bumper gap less
-- SUMO's minGap, i.e. the distance TraCI's getLeader reports and the one IDM's equilibrium
-- s* = minGap + u * tau is measured against, so d0_m is the slack over that equilibrium. The
-- other readings stay available: net_of_min_gap := false compares the bumper-to-bumper gap
-- itself (literal reading), and adding d0_m := 2.5 makes d0 the AVs' own minGap.
create or replace macro platoon_links(
    h_s := parameter_defaults().h_s,
    d0_m := parameter_defaults().d0_m,
    net_of_min_gap := parameter_defaults().net_of_min_gap
) as table
with final as (
    select
        run,
        phase,
        scenario,
        episode,
        t,
        n_av_in_platoons,
        n_platoons
    from step_stats(h_s := h_s, d0_m := d0_m, net_of_min_gap := net_of_min_gap)
    where n_links > 0
)

select * from final
