-- fleets: per run, the AV fleets of its profile (`[[fleets]]`), one row each: its position in
-- the declaration (fleet_index, from 1), name, share of the AVs, the policy its AVs drive by in
-- train and eval, and `network`, the fleet whose network it drives by and trains (its own name,
-- or the one it shares; null for keep and random). A run whose profile declares no fleets has
-- the one fleet `all` of every AV (share 1, dqn), as `vehicles.fleet` names it.
create or replace view fleets as
with declared as (
    select
        run,
        generate_subscripts(json_extract(profile, '$.fleets[*]'), 1) as fleet_index,
        unnest(json_extract(profile, '$.fleets[*]')) as fleet
    from runs
),

named as (
    select
        run,
        fleet_index,
        fleet ->> 'name' as fleet,
        cast(fleet ->> 'share' as double) as share,
        fleet ->> 'policy' as policy,
        nullif(fleet ->> 'shares_network_with', '') as shares_network_with
    from declared
),

undeclared as (
    select run
    from runs
    where run not in (select run from declared)
),

final as (
    select
        run,
        fleet_index,
        fleet,
        share,
        policy,
        case when policy = 'dqn' then coalesce(shares_network_with, fleet) end as network
    from named
    union all
    select
        run,
        1 as fleet_index,
        'all' as fleet,
        1.0 as share,
        'dqn' as policy,
        'all' as network
    from undeclared
)

select * from final
