-- vehicle_fleets: per vehicle per episode (the keys of `vehicles`), the AV's fleet
-- (`vehicles.fleet`), null for HVs. A lake collected before fleets existed has no fleet column:
-- its AVs are all in the one fleet `all` (as a profile without `[[fleets]]` draws them), so the
-- per-fleet relations read every lake. (UNION BY NAME adds the column where it is missing.)
create or replace view vehicle_fleets as
with contract as (
    select cast(null as varchar) as fleet
    where false
),

recorded as (
    select *
    from vehicle_records
    union all by name
    select *
    from contract
),

final as (
    select
        run,
        phase,
        scenario,
        episode,
        veh,
        cls,
        case when cls = 'AV' then coalesce(fleet, 'all') end as fleet
    from recorded
)

select * from final
