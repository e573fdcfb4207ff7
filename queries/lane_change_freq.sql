-- lane_change_freq: per vehicle per episode, the lane changes it completed from from_s on
-- (the paper leaves out the 100 s loading period); vehicles that never change lane count 0.
create or replace macro lane_change_freq(from_s := 100) as table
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

select * from final
