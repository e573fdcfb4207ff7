-- test_moves_match_speeds: data test (must return no rows): steps where a vehicle's advance along
-- the ring since its previous row differs from speed_mps * step_s by more than tol_m (SUMO's
-- Euler update, which `edie_cells` relies on to cut trajectories at section boundaries).
create or replace macro test_moves_match_speeds(tol_m := parameter_defaults().tol_m) as table
with moves as (
    select
        s.run,
        s.phase,
        s.scenario,
        s.episode,
        s.t,
        s.veh,
        s.speed_mps * c.step_s as expected_m,
        s.t - lag(s.t) over w as dt_s,
        c.step_s,
        (s.pos_m - lag(s.pos_m) over w + c.ring_m) % c.ring_m as moved_m
    from steps as s
    inner join config as c using (run)
    window w as (partition by s.run, s.phase, s.scenario, s.episode, s.veh order by s.t)
),

final as (
    select *
    from moves
    where abs(dt_s - step_s) < step_s / 2 and abs(moved_m - expected_m) > tol_m
)

select * from final
