"""The report's top: the policy check, the Pareto verdict and the headline figures beside the
paper's, all from the one `queries.game.headline.headline()` object that `queries summary`
prints. Nothing here judges anything: every verdict, flag and note is the headline's, and this
module only lays it out (a failed training in red words above everything else).
"""

from __future__ import annotations

import dataclasses
import html
from typing import Any

from queries.game.headline import POLICY_WORDS
from queries.summary import FIGURE_HEADER, figures, notes_of
from viz.report.context import Context
from viz.report.style import WARN_COLOR, fmt, pct
from viz.sources import Missing

FAILED_STYLE = "color: #d62728; font-weight: bold"  # a failed training, in red words
WARN_STYLE = f"color: {WARN_COLOR}; font-weight: bold"  # a verdict not established, a λ on a bound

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


def _figure_rows(h: dict[str, Any]) -> list[tuple[str, ...]]:
    """The headline table's rows: the figures `python -m queries summary` shows, the same rows
    (`queries.summary.figures`): figure, this run, paper, unit, agrees."""
    return [dataclasses.astuple(f) for f in figures(h)]


def headline_html(ctx: Context) -> tuple[str, str]:
    """(the policy check, the headline section) of the run, as HTML."""
    h = ctx.headline
    if isinstance(h, Missing):
        return "", (
            "<h2>Headline figures</h2><p class='missing'>No headline figures: "
            f"<code>{_esc(h.relation)}</code>: {_esc(h.why)}.</p>"
        )
    body = [_row([_esc(c) for c in row]) for row in _figure_rows(h)]
    table = _table(list(FIGURE_HEADER), body, "headline")
    notes = "".join(f"<li>{_esc(n)}</li>" for n in notes_of(h))
    section = (
        "<h2>Headline figures</h2>"
        + pareto_html(h)
        + lambda_flag_html(h)
        + "<p class='note'>As <code>python -m queries summary --window "
        + _esc(h["window"])
        + " --json</code> gives them. Figures labelled “the game model's” are the bargaining "
        "game's; the others are measured in the simulation.</p>"
        + table
        + f"<ul class='note headline-notes'>{notes}</ul>"
    )
    return policy_html(h), section
