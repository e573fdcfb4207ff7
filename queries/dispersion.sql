-- dispersion: per time step, how uniform the ring's traffic is: the standard deviation of
-- speeds and of spacings after standardising each to mean 1 over all vehicles at that step
-- (i.e. std / mean, the coefficient of variation; population std, since the step's vehicles
-- are the whole ring). The spacing is front bumper to front bumper (the gap plus the leader's
-- length); vehicles alone in their lane have none. Read by `equilibrium`.
--
-- It reads `step_counts`, per step the same figures plus the per-class vehicle counts and speed
-- sums, which `platoons` (the AV counts) and `pareto` (class mean speeds over windows) read
-- instead of scanning steps again. `step_counts` takes the baseline and eval rows (those the
-- paper's analyses read) from a table computed once, when the catalog is built (the catalog is
-- a snapshot of committed episodes, so the table cannot go stale), and computes the train rows
-- (about 99% of a paper-scale lake, too many to compute at every build) from steps.
create or replace macro step_counts_from_steps() as table
with spacings as (
    select
        s.run,
        s.phase,
        s.scenario,
        s.episode,
        s.t,
        s.cls,
        cast(s.speed_mps as double) as speed_mps,
        s.gap_m + c.veh_length_m as spacing_m
    from steps as s
    inner join config as c using (run)
),

final as (
    select
        run,
        phase,
        scenario,
        episode,
        t,
        count(*) as n_vehicles,
        avg(speed_mps) as speed_mean_mps,
        stddev_pop(speed_mps) / nullif(avg(speed_mps), 0) as speed_sd,
        avg(spacing_m) as spacing_mean_m,
        stddev_pop(spacing_m) / nullif(avg(spacing_m), 0) as spacing_sd,
        count(*) filter (where cls = 'AV') as n_av,
        count(*) filter (where cls = 'HV') as n_hv,
        sum(speed_mps) filter (where cls = 'AV') as av_speed_sum_mps,
        sum(speed_mps) filter (where cls = 'HV') as hv_speed_sum_mps
    from spacings
    group by all
)

select * from final;

create or replace table step_counts_defaults as
select * from step_counts_from_steps()
where phase != 'train';

-- the second branch keeps exactly what the table leaves out; a caller's `phase = 'eval'`
-- contradicts its `phase = 'train'`, so the planner drops it and reads no train file
create or replace view step_counts as
select * from step_counts_defaults
union all
select * from step_counts_from_steps()
where phase = 'train';

create or replace macro dispersion() as table
with final as (
    select
        run,
        phase,
        scenario,
        episode,
        t,
        n_vehicles,
        speed_mean_mps,
        speed_sd,
        spacing_mean_m,
        spacing_sd
    from step_counts
)

select * from final
