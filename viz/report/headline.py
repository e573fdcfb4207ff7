"""The report's top: the policy check, the Pareto verdict and the headline figures beside the
paper's, all from the one `queries.game.headline.headline()` object that `queries summary`
prints. Nothing here judges anything: every verdict, flag and note is the headline's, and this
module only lays it out (a failed training in red words above everything else).
"""

from __future__ import annotations

import html
from typing import Any

from queries.game.headline import POLICY_WORDS
from queries.units import MPS_PER_MPH
from viz.report.context import Context
from viz.report.style import WARN_COLOR, fmt, pct
from viz.sources import Missing

FAILED_STYLE = "color: #d62728; font-weight: bold"  # a failed training, in red words
WARN_STYLE = f"color: {WARN_COLOR}; font-weight: bold"  # a verdict not established, a λ on a bound

CAVEAT = "caveat"  # a row of `_figure_rows` that is a note across the table
REWARD_IS = (
    "mean AV reward per episode: the DQN's reward (w_speed × speed [m/s] − w_lane_change per "
    "completed change) summed over the AVs and the steps after loading"
)


def _esc(value: Any) -> str:
    return html.escape(str(value))


def _row(cells: list[str], style: str = "", header: bool = False) -> str:
    tag = "th" if header else "td"
    attr = f" style='{style}'" if style else ""
    return f"<tr{attr}>" + "".join(f"<{tag}>{c}</{tag}>" for c in cells) + "</tr>"


def _table(head: list[str], body: list[str], css: str = "") -> str:
    cls = f" class='{css}'" if css else ""
    return (
        f"<table{cls}><thead>{_row(head, header=True)}</thead><tbody>{''.join(body)}</tbody>"
        "</table>"
    )


def _scenario_policy_words(p: dict[str, Any]) -> str:
    status = p.get("status")
    if status == "failed":
        short = []
        if p.get("dqn_beats_keep") is False:
            short.append("keep")
        if p.get("dqn_beats_random") is False:
            short.append("random")
        return "FAILED: no more AV reward than " + " or ".join(short or ["a comparator"])
    if status in POLICY_WORDS:
        return POLICY_WORDS[status]
    # a headline without per-scenario statuses: its verdicts as they are
    keep, rnd = fmt(p.get("dqn_beats_keep")), fmt(p.get("dqn_beats_random"))
    return f"beats keep: {keep}; beats random: {rnd}"


def _diff(values: dict[str, Any], comparator: str) -> str:
    """DQN − comparator, mean AV reward per episode, ± the standard error of the per-seed
    paired differences where the relation gives one."""
    se = values.get(f"{comparator}_diff_se")
    return fmt(values.get(f"{comparator}_diff"), 3) + (f" ± {fmt(se, 2)}" if se else "")


def _split(groups: dict[str, Any], group: str) -> str:
    """One group of `gain_split` (the AVs the DQN made change lane, or the others): AVs per
    episode; speed difference against the same vehicles under keep [m/s]; reward difference."""
    g = groups.get(group)
    if g is None:
        return "—"
    return (
        f"{fmt(g['avs_per_episode'], 3)}; {g['speed_diff_mps']:+.2f}; "
        f"{g['reward_diff_per_episode']:+,.0f}"
    )


def policy_html(h: dict[str, Any]) -> str:
    """The policy check, first on the page: the trained DQN's AV reward against `keep` and
    `random` per scenario, in red words when the training failed."""
    policy = h["policy_check"]
    status = policy["status"]
    failed = status == "failed"
    style = FAILED_STYLE if failed else WARN_STYLE if status == "not checked" else ""
    line = policy["line"] if failed else f"Policy check: {policy['line']}."
    split = h.get("gain_split", {})
    body = []
    for p in policy["scenarios"]:
        v = p.get("values") or {}
        if not any(v.get(f"n_{k}") for k in ("eval", "keep", "random")):
            continue  # e.g. a single-class IDM ring: no policy ran there (the line names it)
        words = _scenario_policy_words(p)
        body.append(
            _row(
                [
                    _esc(p["scenario"]),
                    _esc(words),
                    fmt(v.get("av_reward_eval"), 4),
                    fmt(v.get("av_reward_keep"), 4),
                    fmt(v.get("av_reward_random"), 4),
                    fmt(v.get("av_reward_seek"), 4),
                    _diff(v, "keep"),
                    _diff(v, "random"),
                    _diff(v, "seek"),
                    _split(split.get(p["scenario"], {}), "movers"),
                    _split(split.get(p["scenario"], {}), "stayers"),
                    " / ".join(
                        fmt(v.get(f"av_speed_{k}_mps"), 3)
                        for k in ("eval", "keep", "random", "seek", "baseline")
                    ),
                    " / ".join(
                        f"{v.get(f'n_{k}') or 0}" for k in ("eval", "keep", "random", "seek")
                    ),
                ],
                FAILED_STYLE if p.get("status") == "failed" else "",
            )
        )
    table = _table(
        [
            "scenario",
            "verdict",
            "AV reward, DQN",
            "AV reward, keep",
            "AV reward, random",
            "AV reward, seek",
            "DQN − keep (± s.e.)",
            "DQN − random (± s.e.)",
            "DQN − seek (± s.e.)",
            "DQN − keep, AVs that changed lane: AVs; m/s; reward",
            "DQN − keep, the other AVs: AVs; m/s; reward",
            "AV speed DQN / keep / random / seek / no control [m/s]",
            "episodes DQN / keep / random / seek",
        ],
        body,
        "policy",
    )
    return (
        "<section id='policy-check'>"
        f"<p class='policy-line' style='{style}'>{_esc(line)}</p>"
        f"<p class='policy-line'>{_esc(policy['seek_line'])}.</p>"
        f"{table}<p class='note'>AV reward: {_esc(REWARD_IS)}; the DQN must earn more than "
        "both `keep` (its AVs never ask to change lane) and `random` (a uniformly random "
        "possible action every step) on the same seeds. The split pairs each AV with the same "
        "vehicle in its keep twin: the AVs the DQN made change lane after loading, and the "
        "others (AVs per episode; mean speed difference [m/s]; reward difference per episode; "
        "the two add up to DQN − keep).</p></section>"
    )


def pareto_html(h: dict[str, Any]) -> str:
    """The Pareto verdict over every scenario, with the reason for each one not judged."""
    pareto = h["pareto"]
    style = "" if pareto["established"] else WARN_STYLE
    body = []
    for p in pareto["scenarios"]:
        tau = p["min_tau"]
        body.append(
            _row(
                [
                    _esc(p["scenario"]),
                    f"{p['judged_episodes']} of {p['eval_episodes']}",
                    "yes" if p["judged"] else f"no: {_esc(p['why_not_judged'])}",
                    f"{fmt(p['av_ratio'], 4)} / {fmt(p['hv_ratio'], 4)}" if p["judged"] else "—",
                    " / ".join(pct(tau.get(k)) for k in ("HV", "AV", "both"))
                    if p["judged"]
                    else "not judged",
                ],
                "" if p["judged"] else WARN_STYLE,
            )
        )
    table = _table(
        [
            "scenario",
            "eval episodes at equilibrium",
            "judged",
            "speed ratio DRL / no control, AV / HV",
            "smallest τ HV / AV / both [% below no-control speed]",
        ],
        body,
    )
    return (
        f"<p class='pareto-line' style='{style}'>Pareto verdict over all "
        f"{pareto['n_scenarios']} mixed-traffic scenarios ({pareto['n_judged']} judged): "
        f"{_esc(pareto['verdict'])}.</p>{table}"
    )


def lambda_flag_html(h: dict[str, Any]) -> str:
    """λ* on a bound of [0, 1] (or a loss flat in λ), in words beside the loss curve's figure."""
    lam = h.get("lambda")
    if not lam:
        return (
            f"<p class='lambda-flag' style='{WARN_STYLE}'>No λ fit: no eval Edie cell with both "
            f"classes in the {_esc(h['window'])} window.</p>"
        )
    if not (lam.get("on_bound") or lam.get("flat")):
        return ""
    where = f" (λ = {fmt(lam.get('bound'))} of [0, 1])" if lam.get("on_bound") else ""
    return (
        f"<p class='lambda-flag' style='{WARN_STYLE}'>λ* = {lam['lam']:.4f}, "
        f"{_esc(lam['note'])}{_esc(where)}. See the loss curve L(λ) "
        f"[{_esc(lam['loss_unit'])}] in <a href='#fig-lambda'>“Optimal surplus split "
        "factor”</a>.</p>"
    )


def _bound_row(share: str, b: dict[str, Any]) -> tuple[str, str, str]:
    """The segregation bound at one AV share beside the paper's gain, with the fraction of
    that gain it allows; its words where the run cannot form it."""
    label = (
        f"segregation bound at {share} % AV: perfect segregation − no control, from the "
        f"single-class rings (model of the lanes: {b.get('model_of_the_lanes')}; {b.get('is')}) "
        "[veh/h/lane]"
    )
    bound = b.get("bound")
    if bound is None:
        return label, str(b.get("not_measured")), fmt(b.get("paper"), 3)
    value = fmt(bound, 3)
    if b.get("at_edge"):
        value += f" (at the edge of the measured range: the {b['at_edge']} at their densest point)"
    fraction = b.get("fraction_of_paper")
    if fraction is not None:
        value += f"; {pct(fraction)} of the paper's gain"
    return label, value, f"{fmt(b.get('paper'), 3)} (its DRL gain)"


def _figure_rows(h: dict[str, Any]) -> list[tuple[str, str, str]]:
    """(figure, this run, paper) rows of the headline table; every label names its unit."""
    lam = h.get("lambda") or {}
    paper = h.get("paper", {})
    pareto = h["pareto"]
    paper_tau = paper.get("pareto_min_tau", {})
    fitted = {sc: n for sc, n in h["cells_per_scenario"]["eval"].items() if n}
    left = [sc for sc, n in h["cells_per_scenario"]["eval"].items() if not n]
    rows = [
        ("data window of every game figure", f"{h['window']}: {h['window_is']}", "equilibrium"),
        (
            "scenarios whose eval cells the λ fit used [Edie cells with both classes]",
            (", ".join(f"{sc} ({n})" for sc, n in fitted.items()) or "none")
            + (f"; none in the window from {', '.join(left)}" if left else ""),
            "all 12",
        ),
        (
            f"Pareto verdict over all {pareto['n_scenarios']} scenarios "
            f"({pareto['n_judged']} judged)",
            pareto["verdict"],
            f"established at τ = {pct(paper_tau.get('both'))}",
        ),
    ]
    for key, label in (("HV", "HVs"), ("AV", "AVs"), ("both", "both classes")):
        value = pareto["min_tau"].get(key)
        shown = pct(value) if pareto["established"] or key != "both" else "— (not established)"
        rows.append(
            (
                f"smallest τ with {label} Pareto-efficient in every scenario "
                "[% below no-control speed]",
                shown,
                pct(paper_tau.get(key)),
            )
        )
    lam_text = (f"{lam['lam']:.4f}" if lam else "—") + (
        f" ({lam['note']})" if lam.get("note") else ""
    )
    rows += [
        ("surplus split λ* (HVs' share of the surplus) [fraction]", lam_text,
         fmt(paper.get("lambda"), 4)),
        (f"loss L(λ*) [{lam.get('loss_unit', '(m/s)^2')}] ({lam.get('loss_is', 'no fit')})",
         fmt(lam.get("loss")), "—"),
        (
            f"MAE HV / AV / weighted of the λ fit [mph] (paper: {paper.get('mae_unit')}; its "
            "text states no unit)",
            " / ".join(fmt(lam.get(f"mae_{c}_mph")) for c in ("hv", "av", "weighted")),
            " / ".join(fmt(v) for v in paper.get("mae", [])),
        ),
        (
            "the same MAEs [m/s]",
            " / ".join(fmt(lam.get(f"mae_{c}_mps")) for c in ("hv", "av", "weighted")),
            "—",
        ),
        ("density pairs fitted [pairs]", fmt(lam.get("pairs")), "—"),
    ]  # fmt: skip
    gains = h.get("max_flow_gain_vph_lane") or {}
    bounds = h.get("segregation_bound_vph_lane") or {}
    for share in sorted(set(gains) | set(bounds), key=int):
        gain = gains.get(share)
        if gain is not None:
            rows.append(
                (
                    f"max-flow gain at {share} % AV, simulated ({gain.get('sim_is')}) [veh/h/lane]",
                    fmt(gain.get("sim_binned"), 3),
                    fmt(gain.get("paper"), 3),
                )
            )
            rows.append(
                (
                    f"the game model's figure at {share} % AV ({gain.get('model_is')}) "
                    "[veh/h/lane]",
                    fmt(gain.get("model"), 3),
                    "— (the paper's is simulated)",
                )
            )
        if share in bounds:
            rows.append(_bound_row(share, bounds[share]))
    keys = ("slope", "intercept", "p_value", "r", "n")
    paper_reg = paper.get("surplus_vs_gain", {})
    for label, reg, ref in (
        (f"per eval {h.get('surplus_level')} (p: see the caveat below)",
         h.get("surplus_vs_gain"), paper_reg),
        ("per eval episode (independent runs)", h.get("surplus_vs_gain_episodes"), {}),
    ):  # fmt: skip
        rows.append(
            (
                f"the game model's surplus [%] on the spatial organisation gain ΔM "
                f"[dimensionless], {label}: slope [% per unit ΔM] / intercept [%] / p / r / n",
                " / ".join(fmt((reg or {}).get(k)) for k in keys),
                " / ".join(fmt(ref.get(k)) for k in keys),
            )
        )
        if reg and reg.get("caveat"):
            rows.append((CAVEAT, f"Caveat: {reg['caveat']}.", ""))
    for c in h.get("idm_check") or []:
        rows.append(
            (
                f"the game model's nominal IDM speed u_{c['cls']}(k) against the {c['cls']}-only "
                "rings: MAE [mph] (m/s) over cells",
                f"{fmt(c['mae_mps'] / MPS_PER_MPH)} ({fmt(c['mae_mps'])}) over {c['cells']}",
                "“a close match”",
            )
        )
    pooled = {r["cls"]: r for r in h.get("lane_changes") or [] if r.get("scenario") == "ALL"}
    paper_lc = paper.get("lane_changes", {})
    for cls in ("AV", "HV"):
        r = pooled.get(cls)
        if r is None:
            continue
        rows.append(
            (
                f"lane changes per {cls} per episode after loading, DRL / no control "
                "(Mann–Whitney p), all scenarios pooled",
                f"{fmt(r['mean_eval'])} / {fmt(r['mean_baseline'])} (p = {fmt(r['p_value'], 2)})",
                str(paper_lc.get(cls, "—")),
            )
        )
    return rows


def headline_html(ctx: Context) -> tuple[str, str]:
    """(the policy check, the headline section) of the run, as HTML."""
    h = ctx.headline
    if isinstance(h, Missing):
        return "", (
            "<h2>Headline figures</h2><p class='missing'>No headline figures: "
            f"<code>{_esc(h.relation)}</code>: {_esc(h.why)}.</p>"
        )
    body = []
    for a, b, c in _figure_rows(h):
        if a == CAVEAT:  # the p-value's caveat, under its row across the table
            body.append(f"<tr><td colspan='3' class='caveat'>{_esc(b)}</td></tr>")
        else:
            body.append(_row([_esc(a), _esc(b), _esc(c)]))
    table = _table(["figure", "this run", "paper"], body, "headline")
    section = (
        "<h2>Headline figures</h2>"
        + pareto_html(h)
        + lambda_flag_html(h)
        + "<p class='note'>As <code>python -m queries summary --window "
        + _esc(h["window"])
        + " --json</code> gives them. Figures labelled “the game model's” are the bargaining "
        "game's; the others are measured in the simulation.</p>" + table
    )
    return policy_html(h), section
