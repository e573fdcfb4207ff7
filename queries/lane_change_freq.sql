-- lane_change_freq: per vehicle per episode, the lane changes it completed from from_s on
-- (the paper leaves out the 100 s loading period); vehicles that never change lane count 0.
create or replace macro lane_change_freq_from_steps(from_s := 100) as table
with final as (
    select
        run,
        phase,
        scenario,
        episode,
        veh,
        cls,
        count(*) filter (where t >= from_s and lane_change != 0) as lane_changes
    from steps
    group by all
)

select * from final;

-- At the paper's parameters the baseline and eval rows (those the paper's analyses read) come
-- from a table computed once, when the catalog is built (the catalog is a snapshot of committed
-- episodes, so the table cannot go stale); the train rows (about 99% of a paper-scale lake, too
-- many to compute at every build) and other parameters are computed from steps. The second
-- branch keeps exactly what the table leaves out. A caller's `phase = 'eval'` contradicts its
-- `phase = 'train'`, so the planner drops it and an eval query reads no train file (a
-- `phase in (...)` reaches the steps scan too, but not every join inside: prefer equalities).
create or replace table lane_change_freq_defaults as
select * from lane_change_freq_from_steps()
where phase != 'train';

create or replace macro lane_change_freq(from_s := 100) as table
select * from lane_change_freq_defaults
where from_s = 100
union all
select * from lane_change_freq_from_steps(from_s := from_s)
where not (from_s = 100) or phase = 'train'
