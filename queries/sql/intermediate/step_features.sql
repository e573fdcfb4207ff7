-- step_features: per steps row, what the per-step metrics aggregate: the row's keys, class, speed
-- [m/s], AV reward, spacing (front bumper to front bumper: the gap plus the leader's length; null
-- for a vehicle alone in its lane), the cell of its front bumper among `cells` equal longitudinal
-- cells of the ring, and `linked`: an AV whose same-lane leader is an AV (the class of the
-- episode's `vehicles` record) and whose gap to it is at most u * h_s + d0_m (u its speed; with
-- net_of_min_gap the gap less minGap; `platoon_links` says why): a link of the
-- paper's platoons.
create or replace macro step_features(
    h_s := parameter_defaults().h_s,
    d0_m := parameter_defaults().d0_m,
    net_of_min_gap := parameter_defaults().net_of_min_gap,
    cells := parameter_defaults().cells
) as table
with final as (
    select
        s.run,
        s.phase,
        s.scenario,
        s.episode,
        s.t,
        s.lane,
        s.veh,
        s.leader,
        s.cls,
        s.lane_change,
        s.reward,
        cast(s.speed_mps as double) as speed_mps,
        s.gap_m + c.veh_length_m as spacing_m,
        -- pos_m may round up to the ring length in float32: the modulo puts it back in cell 0
        cast(floor(s.pos_m / (c.ring_m / cells)) as integer) % cells as cell,
        coalesce(
            s.cls = 'AV'
            and l.cls = 'AV'
            and s.gap_m - case when net_of_min_gap then c.min_gap_m else 0 end
            <= s.speed_mps * h_s + d0_m,
            false
        ) as linked
    from steps as s
    inner join config as c using (run)
    left join vehicle_records as l
        on
            l.run = s.run
            and l.phase = s.phase
            and l.scenario = s.scenario
            and l.episode = s.episode
            and l.veh = s.leader
)

select * from final
