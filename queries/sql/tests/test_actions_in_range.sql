-- test_actions_in_range: data test (must return no rows): AV actions other than 0 (keep),
-- 1 (left) or 2 (right); a change chosen that was not possible at that step (could_left,
-- could_right); an action without its possible actions or the reverse; and actions in the
-- baseline (the only phase whose AVs take none) or by vehicles other than AVs.
create or replace macro test_actions_in_range() as table
with final as (
    select
        run,
        phase,
        scenario,
        episode,
        t,
        veh,
        cls,
        action,
        could_left,
        could_right
    from steps
    where
        (action is null) != (could_left is null)
        or (action is null) != (could_right is null)
        or (
            action is not null
            and (
                action not in (0, 1, 2)
                or phase = 'baseline'
                or cls != 'AV'
                or (action = 1 and not could_left)
                or (action = 2 and not could_right)
            )
        )
)

select * from final
