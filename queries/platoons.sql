-- platoons: per time step, the paper's constant-time-headway (CTH) platoons of AVs.
--
-- An AV is linked to its same-lane leader when the leader is an AV and the gap is at most
-- u * h_s + d0_m, u the follower's speed (h_s = h*_AA = 1 s, d0_m = 1 m, the paper's values).
-- A platoon is a maximal chain of linked AVs; a chain that closes around the ring (every
-- vehicle of a lane an AV, every one linked) is one platoon. Pe = share of AVs in platoons,
-- Ps = platoons per AV (one leader each), B = Pe - Ps.
--
-- "Gap": with net_of_min_gap (the default) the gap compared is the bumper-to-bumper gap less
-- SUMO's minGap, i.e. the distance TraCI's getLeader reports and the one IDM's equilibrium
-- s* = minGap + u * tau is measured against, so d0_m is the slack over that equilibrium. The
-- other readings stay available: net_of_min_gap := false compares the bumper-to-bumper gap
-- itself (literal reading), and adding d0_m := 2.5 makes d0 the AVs' own minGap.
--
-- Counting without walking chains: each lane's leader relation is one cycle, so the links form
-- paths and at most one closed ring per lane. A path of k AVs has k - 1 links and one head
-- (the front AV, which has a linked follower but no link of its own), so
-- AVs in platoons = links + heads and platoons = heads + closed rings.
create or replace macro platoons(h_s := 1.0, d0_m := 1.0, net_of_min_gap := true) as table
with av_counts as (
    select
        run,
        phase,
        scenario,
        episode,
        t,
        count(*) filter (where cls = 'AV') as n_av
    from steps
    group by all
),

links as (
    select
        s.run,
        s.phase,
        s.scenario,
        s.episode,
        s.t,
        s.lane,
        s.veh,
        s.leader
    from steps as s
    inner join vehicles as l
        on
            l.run = s.run
            and l.phase = s.phase
            and l.scenario = s.scenario
            and l.episode = s.episode
            and l.veh = s.leader
    inner join config as c on c.run = s.run
    where
        s.cls = 'AV'
        and l.cls = 'AV'
        and s.gap_m - case when net_of_min_gap then c.min_gap_m else 0 end
        <= s.speed_mps * h_s + d0_m
),

chained as (
    -- a link is chained when its leader is itself linked to the AV ahead of it
    select
        f.run,
        f.phase,
        f.scenario,
        f.episode,
        f.t,
        f.lane,
        a.veh is not null as is_chained
    from links as f
    left join links as a
        on
            a.run = f.run
            and a.phase = f.phase
            and a.scenario = f.scenario
            and a.episode = f.episode
            and a.t = f.t
            and a.veh = f.leader
),

lanes as (
    select
        run,
        phase,
        scenario,
        episode,
        t,
        lane,
        count(*) as n_links,
        count(*) filter (where not is_chained) as n_heads
    from chained
    group by all
),

steps_linked as (
    select
        run,
        phase,
        scenario,
        episode,
        t,
        sum(n_links) as n_links,
        sum(n_heads) as n_heads,
        count(*) filter (where n_heads = 0) as n_rings
    from lanes
    group by all
),

counts as (
    select
        a.run,
        a.phase,
        a.scenario,
        a.episode,
        a.t,
        a.n_av,
        cast(coalesce(p.n_links + p.n_heads, 0) as bigint) as n_av_in_platoons,
        cast(coalesce(p.n_heads + p.n_rings, 0) as bigint) as n_platoons
    from av_counts as a
    left join steps_linked as p using (run, phase, scenario, episode, t)
),

final as (
    select
        *,
        n_av_in_platoons / nullif(n_av, 0) as pe,
        n_platoons / nullif(n_av, 0) as ps,
        (n_av_in_platoons - n_platoons) / nullif(n_av, 0) as b
    from counts
)

select * from final
