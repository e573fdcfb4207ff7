-- platoons: per time step, the paper's constant-time-headway (CTH) platoons of AVs: the AVs,
-- those in platoons, the platoons, Pe = share of AVs in platoons, Ps = platoons per AV (one
-- leader each) and B = Pe - Ps, from `step_stats` (whose file says how it counts the chains;
-- `platoon_links` says what "linked" and "gap" mean); the parameters are the same.
create or replace macro platoons(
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
        n_av,
        n_av_in_platoons,
        n_platoons,
        n_av_in_platoons / nullif(n_av, 0) as pe,
        n_platoons / nullif(n_av, 0) as ps,
        (n_av_in_platoons - n_platoons) / nullif(n_av, 0) as b
    from step_stats(h_s := h_s, d0_m := d0_m, net_of_min_gap := net_of_min_gap)
)

select * from final
