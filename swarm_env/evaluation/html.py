"""A leaderboard as a static web page: ``swarm-env leaderboard ... --html DIR``, or from a board already written,
``python -m swarm_env.evaluation.html leaderboard/v1-quick/leaderboard.json DIR``.

The page is made from ``leaderboard.json`` alone (the board's result: its tables, pair verdicts, records and
provenance) and needs no network to be viewed: one ``index.html`` with its style inline, and beside it only files
it names. It computes no statistic of its own beyond per-variant point figures: every "told apart", "tied" and
"too few episodes" is the board's verdict (``scores.compare_pairs``, Holm-corrected over a table's pairs). In order:

- a summary, one row per track: the strongest scripted local rule, the oracle, the best local policy and the best
  learned or submitted policy, each with its IQM and the board's verdict against the strongest rule, and the
  track's headroom; then links to every section;
- per track: what it measures (the suite's description of the track), its table ranked by IQM with 95 % CIs, where
  policies the board cannot tell apart share a rank ("tied") and ranks the board could not test say "too few
  episodes"; a per-variant table (IQM, fail rate, median time over the lower bound); the performance profiles
  (``profile_*.png``) and a short animation (``anim_*.gif``) of one episode of the track's task with the fewest
  robots: the board's best learned or submitted policy beside the strongest scripted rule;
- the overall tables, the probability-of-improvement matrices from the board's pairs (``poi_*.png``), a card per
  policy (what it is, where it comes from, its parameters or training budget and learning curve, its code and
  checkpoint hashes, privileged or local), a glossary of the columns, and the provenance with the command that
  regenerates the board.

Every policy keeps one colour in every plot (``swarm_env.evaluation.colours``: 24 distinct colours, in the order
the board ran its policies). The folder is written as one set (``swarm_env.io.atomic_folder``) and holds nothing
else.
"""

from __future__ import annotations

import argparse
import html
import io
import json
import math
import re
import sys
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from swarm_env import checks
from swarm_env.evaluation.scores import ALPHA, MIN_EPISODES_PER_TASK
from swarm_env.io import atomic_folder, atomic_savefig, atomic_write_bytes, atomic_write_text, read_text_file

ANIMATION_SECONDS = 12.0
"""Simulated seconds an animation shows."""
ANIMATION_FPS = 4
"""Frames per simulated second of an animation (its playback speed is real time x 2)."""
FRAME_PX = 260
"""Width and height of each policy's panel in an animation, pixels."""
LABEL_PX = 16
"""Height of the band above the panels that names their policies, pixels."""
V0_KIND = "formation"
"""How a v0 board's episodes are scored on the page (its own table ranks raw figures)."""


def is_page_file(name: str) -> bool:
    """The files of a page folder (it is replaced as a whole, so it may hold nothing else)."""
    return name == "index.html" or (name.endswith((".png", ".gif")) and re.fullmatch(r"[a-z0-9_.-]+", name) is not None)


def _slug(text: str) -> str:
    return re.sub(r"[^a-z0-9]+", "-", text.lower()).strip("-") or "x"


def _rows(v: Mapping[str, Any]) -> list[dict[str, Any]]:
    """A table's ranked rows: the local-view policies, then those with the privileged (whole-ring) view."""
    return [*v["rows"], *({**r, "policy_label": f"{r['policy']} (privileged)"} for r in v.get("privileged_rows", []))]


def sections_of(result: Mapping[str, Any], scorer: Any) -> dict[str, dict[str, Any]]:
    """Per track: its score kind, tasks ((scenario, variant) pairs) and rows (ranked, with ``iqm`` and ``iqm_ci95``).
    A v0 board is one section, its rows scored here (``V0_KIND``) in the board's order."""
    if "tracks" in result:
        return {t: {"kind": v["kind"], "tasks": [tuple(x) for x in v["tasks"]], "rows": _rows(v)}
                for t, v in result["tracks"].items()}
    from swarm_env.evaluation.scores import iqm_with_ci

    records = result["records"]
    tasks = sorted({(r["scenario"], r["variant"]) for r in records})
    kinds = dict.fromkeys({r["scenario"] for r in records}, V0_KIND)
    rows = []
    for row in result["rows"]:
        iqm, lo, hi = iqm_with_ci(_scores(records, kinds, tasks, row["policy"], scorer))
        rows.append({**row, "iqm": iqm, "iqm_ci95": [lo, hi]})
    return {"all scenarios": {"kind": V0_KIND, "tasks": tasks, "rows": rows}}


def overall_of(result: Mapping[str, Any], sections: Mapping[str, Mapping[str, Any]]) -> dict[str, dict[str, Any]]:
    """Per score kind: the overall table's tasks and rows (a v0 board: its one section)."""
    if "overall" in result:
        tables = result["overall"]
        if "rows" in tables:  # a board written before the overall tables were split by score kind: one table
            tables = {"every": tables}
        return {k: {"tasks": [tuple(t) for t in v["tasks"]], "rows": _rows(v)} for k, v in tables.items()}
    sec = next(iter(sections.values()))
    return {sec["kind"]: {"tasks": sec["tasks"], "rows": sec["rows"]}}


def scorer_of(result: Mapping[str, Any]) -> Any:
    """The board's scorer (its suite's scoring, prepared on its records), or the v1 episode score for a v0 board."""
    from swarm_env.evaluation.scores import V1_SCORING
    from swarm_env.evaluation.suites import SUITES

    suite = SUITES.get(result.get("suite", ""))
    scoring = suite.scoring if suite is not None and suite.scoring is not None else V1_SCORING
    return scoring.prepare(result["records"])


def _scores(records: Sequence[Mapping[str, Any]], kinds: Mapping[str, str], tasks: Sequence[tuple[str, str]],
            policy: str, scorer: Any) -> list[list[float]]:
    """The policy's scores on each task, in episode order."""
    by_task: dict[tuple[str, str], list[Mapping[str, Any]]] = {}
    for r in records:
        if r["policy"] == policy:
            by_task.setdefault((r["scenario"], r["variant"]), []).append(r)
    return [[scorer.score(r, kinds[t[0]]) for r in sorted(by_task.get(tuple(t), []), key=lambda r: r["episode"])]
            for t in tasks]


def _kinds(sections: Mapping[str, Mapping[str, Any]]) -> dict[str, str]:
    return {t[0]: s["kind"] for s in sections.values() for t in s["tasks"]}


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


# ------------------------------------------------------------------ policies: colour, kind, the board's verdicts
def board_policies(result: Mapping[str, Any]) -> list[str]:
    """The board's policies in the order it ran them (its provenance), then any other that has records: the order
    that gives every policy its colour (``colours.policy_styles``)."""
    names = list((result.get("provenance") or {}).get("policies") or {})
    return list(dict.fromkeys([*names, *(r["policy"] for r in result["records"])]))


def _prov_policies(result: Mapping[str, Any]) -> dict[str, Any]:
    return dict((result.get("provenance") or {}).get("policies") or {})


def _registered(policy: str) -> Any:
    """The registration of a registered name, or None (a ``module:Attr`` name or a checkpoint: nothing imported)."""
    from swarm_env.policies import is_checkpoint_name, policy_spec

    if is_checkpoint_name(policy) or ":" in policy:
        return None
    return policy_spec(policy)


def is_learned(policy: str, prov: Mapping[str, Any] | None = None) -> bool:
    """A learned policy: a checkpoint file, or one whose entry point is in the learned-policy package."""
    from swarm_env.policies import is_checkpoint_name

    if is_checkpoint_name(policy):
        return True
    entry = ((prov or {}).get(policy) or {}).get("entry_point")
    if entry is None:
        spec = _registered(policy)
        entry = policy if spec is None else spec.entry_point
    return entry.startswith("swarm_env.agents")


def is_submitted(policy: str, prov: Mapping[str, Any] | None = None) -> bool:
    """Not one of this package's own policies: a checkpoint file named on the command line, a ``module:Attr`` name,
    or a name that another installed package registers (its code's distribution is not swarm_env)."""
    from swarm_env.policies import is_checkpoint_name

    if is_checkpoint_name(policy) or ":" in policy:
        return True
    p = (prov or {}).get(policy)
    if p is not None:
        return (p.get("code") or {}).get("distribution") != "swarm_env"
    spec = _registered(policy)
    return spec is None or not spec.entry_point.startswith("swarm_env.")


def strongest_rule(rows: Sequence[Mapping[str, Any]], headroom: Mapping[str, Any] | None = None) -> str | None:
    """The strongest scripted local rule: the board's headroom line names it; else the best-ranked local row among
    the registered scripted local rules (``PolicySpec.scripted_local``)."""
    if headroom and headroom.get("best_scripted"):
        return str(headroom["best_scripted"])
    from swarm_env.policies import scripted_local_policies

    local = set(scripted_local_policies())
    return next((r["policy"] for r in rows if r["policy"] in local and not r.get("privileged")), None)


def best_learned_or_submitted(rows: Sequence[Mapping[str, Any]], prov: Mapping[str, Any] | None = None) -> str | None:
    """The best-ranked submitted policy, else the best-ranked learned one (None: the board has neither)."""
    names = [r["policy"] for r in rows]
    return (next((p for p in names if is_submitted(p, prov)), None)
            or next((p for p in names if is_learned(p, prov)), None))


def animation_pair(rows: Sequence[Mapping[str, Any]], headroom: Mapping[str, Any] | None = None,
                   prov: Mapping[str, Any] | None = None) -> list[str]:
    """What a track's animation shows: the board's best learned or submitted policy (``best_learned_or_submitted``)
    beside the strongest scripted local rule; the best-ranked policy alone when the board has neither."""
    pair = [p for p in (best_learned_or_submitted(rows, prov), strongest_rule(rows, headroom)) if p is not None]
    return list(dict.fromkeys(pair)) or [r["policy"] for r in rows[:1]]


TOLD_APART, TIED, TOO_FEW = "distinct", "not distinct", "too few episodes"
"""The verdicts of a board's pairs (``scores.compare_pairs``)."""


def pair_between(pairs: Sequence[Mapping[str, Any]], a: str, b: str) -> dict[str, Any] | None:
    """The board's comparison of ``a`` and ``b`` oriented as P(a > b), or None when the board compared them not."""
    for p in pairs:
        if (p["x"], p["y"]) == (a, b):
            return dict(p)
        if (p["x"], p["y"]) == (b, a):
            lo, hi = p["ci95"]
            return {**p, "x": a, "y": b, "p": 1.0 - p["p"], "ci95": [1.0 - hi, 1.0 - lo]}
    return None


def verdict_text(pair: Mapping[str, Any] | None) -> str:
    """A pair's verdict in words, with P(X > Y), its CI and the Holm-corrected p-value."""
    if pair is None:
        return "not compared"
    if pair.get("verdict") == TOO_FEW:
        return f"too few episodes to compare (fewer than {MIN_EPISODES_PER_TASK} on some task)"
    lo, hi = pair["ci95"]
    said = "told apart" if pair.get("verdict") == TOLD_APART else "tied: cannot be told apart"
    holm = pair.get("p_holm")
    return (f"{said} (P = {pair['p']:.2f} [{lo:.2f}, {hi:.2f}]"
            + (f", Holm p = {holm:.3g})" if holm is not None else ")"))


def rank_groups(rows: Sequence[Mapping[str, Any]], pairs: Sequence[Mapping[str, Any]]) -> list[dict[str, Any]]:
    """Per ranked row, its shared rank: walking down the ranking, a row joins the group of the row that leads the
    group above it unless the board told the two apart (a tie and an untested pair both join). Each entry:
    ``rank`` ("3" or "3-7"), ``group`` (0, 1, ...), ``status`` ("", "tied" or "too few episodes": the leader's
    verdict against this row; on the leader, the group's), ``size``. With no pairs (a board that tests none, or
    one row) every row is its own group."""
    if not pairs:
        return [{"rank": "-" if r.get("rank", k + 1) is None else str(r.get("rank", k + 1)), "group": k, "status": "",
                 "size": 1} for k, r in enumerate(rows)]
    groups: list[list[int]] = []
    status: dict[int, str] = {}
    for i, r in enumerate(rows):
        if groups:
            pair = pair_between(pairs, rows[groups[-1][0]]["policy"], r["policy"])
            if pair is not None and pair.get("verdict") != TOLD_APART:
                groups[-1].append(i)
                status[i] = "too few episodes" if pair.get("verdict") == TOO_FEW else "tied"
                continue
        groups.append([i])
    out: list[dict[str, Any]] = [{} for _ in rows]
    for g, members in enumerate(groups):
        first, last = members[0] + 1, members[-1] + 1
        label = str(first) if first == last else f"{first}-{last}"
        said = {status[i] for i in members[1:]}
        lead = "too few episodes" if "too few episodes" in said else ("tied" if said else "")
        for i in members:
            out[i] = {"rank": label, "group": g, "status": status.get(i, lead), "size": len(members)}
    return out


def section_pairs(result: Mapping[str, Any], name: str, sec: Mapping[str, Any], records, kinds, scorer
                  ) -> tuple[list[dict[str, Any]], list[dict[str, Any]]]:
    """(local pairs, privileged pairs) of a section: the board's own; a v0 board stores none, so its section's are
    compared here by the boards' one comparison (``scores.compare_pairs``) on the page's scores."""
    if "tracks" in result:
        v = result["tracks"][name]
        return list(v.get("pairs") or []), list(v.get("privileged_pairs") or [])
    from swarm_env.evaluation.scores import compare_pairs

    return compare_pairs([(r["policy"], _scores(records, kinds, sec["tasks"], r["policy"], scorer))
                          for r in sec["rows"]]), []


# ------------------------------------------------------------------ plots
def plot_profile(records, kinds, scorer, section: Mapping[str, Any], title: str, path: Path,
                 styles: Mapping[str, tuple[str, str]] | None = None) -> None:
    """The performance profiles of one track's ranked policies, with 95 % bands, the legend outside the axes
    (privileged policies dashed); ``styles``: policy -> (colour, line style) fixed across the page's plots."""
    from swarm_env.evaluation.colours import policy_styles
    from swarm_env.evaluation.scores import performance_profile

    plt = _plt()
    rows = list(section["rows"])
    styles = styles or policy_styles([r["policy"] for r in rows])
    fig, ax = plt.subplots(figsize=(10.5, 5.4))
    taus = np.linspace(0.0, 1.0, 101)
    for row in rows:
        scores = _scores(records, kinds, section["tasks"], row["policy"], scorer)
        if not any(scores):
            continue
        prof, lo, hi = performance_profile([s for s in scores if s], taus)
        colour, style = styles.get(row["policy"], ("#444444", "-"))
        ax.plot(taus, prof, label=row.get("policy_label", row["policy"]), color=colour, lw=1.7,
                ls="--" if row.get("privileged") or "(privileged)" in row.get("policy_label", "") else style)
        ax.fill_between(taus, lo, hi, color=colour, alpha=0.12, lw=0)
    ax.set(title=f"{title}: performance profiles (95% bands)", xlabel="normalised score tau",
           ylabel="fraction of episodes > tau", xlim=(0, 1), ylim=(0, 1.02))
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0, frameon=False,
              ncol=2 if len(rows) > 18 else 1)
    atomic_savefig(fig, path, dpi=100, bbox_inches="tight")
    plt.close(fig)


def poi_from_pairs(pairs: Sequence[Mapping[str, Any]], policies: Sequence[str]) -> tuple[np.ndarray, list[list[str]]]:
    """P(row > column) from the board's pairs, and each cell's verdict ("" on the diagonal, "not compared" where the
    board has no pair)."""
    n = len(policies)
    m = np.full((n, n), np.nan)
    verdicts = [["" for _ in range(n)] for _ in range(n)]
    for i, x in enumerate(policies):
        for j, y in enumerate(policies):
            if i != j:
                pair = pair_between(pairs, x, y)
                verdicts[i][j] = "not compared" if pair is None else str(pair.get("verdict"))
                if pair is not None and pair.get("verdict") != TOO_FEW:
                    m[i, j] = pair["p"]
    return m, verdicts


def plot_poi(m: np.ndarray, verdicts: Sequence[Sequence[str]], policies: Sequence[str], title: str,
             path: Path) -> None:
    """The matrix of P(row > column): a number where the board compared the pair (bold where it told them apart),
    a grey cell where it had too few episodes to compare them."""
    plt = _plt()
    n = len(policies)
    size = 2.2 + 0.5 * n
    fig, ax = plt.subplots(figsize=(size + 1.6, size))
    im = ax.imshow(m, vmin=0, vmax=1, cmap="RdBu")
    for i in range(n):
        for j in range(n):
            if i == j:
                continue
            if verdicts[i][j] in (TOO_FEW, "not compared"):
                ax.add_patch(plt.Rectangle((j - 0.5, i - 0.5), 1, 1, color="#d9d9d9", hatch="//", fill=True,
                                           ec="#b0b0b0", lw=0))
            elif np.isfinite(m[i, j]):
                ax.text(j, i, f"{m[i, j]:.2f}", ha="center", va="center", fontsize=7,
                        fontweight="bold" if verdicts[i][j] == TOLD_APART else "normal",
                        color="white" if abs(m[i, j] - 0.5) > 0.3 else "black")
    ax.set_xticks(range(n), policies, rotation=45, ha="right", fontsize=8)
    ax.set_yticks(range(n), policies, fontsize=8)
    ax.set(title=title, xlabel="column policy Y", ylabel="row policy X")
    fig.colorbar(im, ax=ax, fraction=0.046, pad=0.04, label="P(X > Y)")
    fig.text(0.01, 0.005, "bold: told apart (Holm-corrected); grey hatched: too few episodes to compare",
             fontsize=7, color="#555555")
    fig.tight_layout()
    atomic_savefig(fig, path, dpi=100)
    plt.close(fig)


# ------------------------------------------------------------------ animation
def _frames(policy: str, scenario_id: str, variant: str, seed: int, kwargs: Mapping[str, Any]) -> list[np.ndarray]:
    from swarm_env.core import make_core
    from swarm_env.evaluation.harness import episode_plan, policy_config, resolve_policy
    from swarm_env.evaluation.scenarios import get_scenario
    from swarm_env.render import Renderer
    from swarm_env.rollout import rollout

    sc = get_scenario(scenario_id)
    cfg = dict(sc.configs())[variant]
    cfg = policy_config(policy, cfg)
    pol = resolve_policy(policy, cfg, **dict(kwargs))  # built from the variant's config, as on the board
    cfg = cfg.resolve(seed)  # the episode's own values where the variant draws them per episode
    core = make_core(cfg, batch_size=1)
    core.reset(seed=[seed])
    every = max(1, round(1.0 / (ANIMATION_FPS * cfg.tick_s)))
    last = round(ANIMATION_SECONDS / cfg.tick_s)
    frames: list[np.ndarray] = []
    renderer = Renderer(core, mode="rgb_array", fps=ANIMATION_FPS, width=FRAME_PX, height=FRAME_PX)

    def grab(c: Any) -> None:
        if c.tick[0] % every == 0 and c.tick[0] <= last:
            frames.append(renderer.draw(0))

    grab(core)
    rollout(core, pol, episode_plan(sc.transport).phases(), on_tick=grab, stop=lambda c: c.tick[0] >= last)
    renderer.close()
    return frames


def animation_gif(policies: Sequence[str], task: tuple[str, str], seed: int,
                  policy_kwargs: Mapping[str, Mapping[str, Any]]) -> bytes:
    """One episode (``task``, ``seed``) of each policy, side by side, each panel labelled with its policy."""
    from PIL import Image, ImageDraw

    runs = [_frames(p, task[0], task[1], seed, policy_kwargs.get(p, {})) for p in policies]
    n = max(len(f) for f in runs)
    images = []
    for k in range(n):
        strip = Image.new("RGB", (FRAME_PX * len(policies), FRAME_PX + LABEL_PX), (255, 255, 255))
        draw = ImageDraw.Draw(strip)
        for i, (p, frames) in enumerate(zip(policies, runs)):
            strip.paste(Image.fromarray(frames[min(k, len(frames) - 1)]), (i * FRAME_PX, LABEL_PX))
            draw.text((i * FRAME_PX + 6, 3), p, fill=(20, 20, 20))  # the policy's name above its panel
        images.append(strip.quantize(colors=64))
    buf = io.BytesIO()
    images[0].save(buf, format="GIF", save_all=True, append_images=images[1:], duration=1000 // (2 * ANIMATION_FPS),
                   loop=0, optimize=True)
    return buf.getvalue()


# ------------------------------------------------------------------ tables
def _fmt(x: Any, spec: str = ".3f") -> str:
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "-"
    if isinstance(x, list | tuple):
        return "[" + ", ".join(_fmt(v, spec) for v in x) + "]"
    return format(x, spec) if checks.is_real(x) else str(x)


V0_COLUMNS = [("success_rate", "success", ".0%"), ("time_to_goal_median_s", "median time to G (s)", ".1f"),
              ("time_over_bound_median", "median time / bound", ".2f"),
              ("safe_rate_failures", "safe rate under failures", ".1%"), ("recovery_median_s", "median recovery (s)",
                                                                          ".1f")]
"""The figure columns of a v0 board's rows."""


def figure_columns(kind: str, rows: Sequence[Mapping[str, Any]]) -> list[tuple[str, str, str]]:
    """(row key, column title, format) of the figures a table shows beside the score: the board's own columns of
    that score kind (``track_board.FIGURE_COLUMNS``), else the v0 columns its rows carry."""
    from swarm_env.evaluation.track_board import FIGURE_COLUMNS

    cols = FIGURE_COLUMNS.get(kind) or V0_COLUMNS
    return [c for c in cols if any(c[0] in r for r in rows)]


def _swatch(policy: str, styles: Mapping[str, tuple[str, str]]) -> str:
    colour = styles.get(policy, ("#888888", "-"))[0]
    return f"<span class='sw' style='background:{colour}'></span>"


def policy_link(policy: str, styles: Mapping[str, tuple[str, str]], label: str | None = None) -> str:
    return (f"{_swatch(policy, styles)}<a href='#policy-{_slug(policy)}'>{html.escape(label or policy)}</a>")


def ranked_table_html(rows: Sequence[Mapping[str, Any]], pairs: Sequence[Mapping[str, Any]], kind: str,
                      styles: Mapping[str, tuple[str, str]]) -> str:
    """A ranked table: rank shared by policies the board cannot tell apart, the status ("tied", "too few
    episodes"), episodes, IQM [95 % CI], fail rate and the score kind's figures."""
    cols = figure_columns(kind, rows)
    groups = rank_groups(rows, pairs)
    head = "".join(f"<th>{html.escape(title)}</th>" for _, title, _ in cols)
    out = ["<table class='ranked sortable'><thead><tr><th>rank</th><th>policy</th><th>told apart?</th>"
           f"<th>episodes</th><th>IQM score [95% CI]</th><th>fail rate</th>{head}</tr></thead><tbody>"]
    for r, g in zip(rows, groups):
        lo, hi = r["iqm_ci95"]
        status = g["status"]
        badge = (f"<span class='badge {'few' if status == TOO_FEW else 'tie'}'>{html.escape(status)}</span>"
                 if status else ("<span class='badge apart'>yes</span>" if pairs else "-"))
        cells = "".join(f"<td>{_fmt(r.get(k), f)}</td>" for k, _, f in cols)
        fail = r.get("fail_rate")
        out.append(f"<tr class='g{g['group'] % 2}' data-group='{g['group']}'><td>{g['rank']}</td>"
                   f"<td>{policy_link(r['policy'], styles, r.get('policy_label'))}</td><td>{badge}</td>"
                   f"<td>{r['episodes']}</td><td>{_fmt(r['iqm'])} [{_fmt(lo)}, {_fmt(hi)}]</td>"
                   f"<td>{_fmt(fail, '.0%')}</td>{cells}</tr>")
    out.append("</tbody></table>")
    return "".join(out)


def ties_note_html(pairs: Sequence[Mapping[str, Any]]) -> str:
    """What the table's shared ranks mean, from the board's pairs: how many pairs it tested, how many it told
    apart, how many had too few episodes."""
    if not pairs:
        return ""
    few = sum(p.get("verdict") == TOO_FEW for p in pairs)
    apart = sum(p.get("verdict") == TOLD_APART for p in pairs)
    tested = len(pairs) - few
    text = (f"The board tested {tested} of the {len(pairs)} pairs of this table (Holm-corrected over those "
            f"{tested}) and told {apart} apart. " if tested else f"The board tested none of the {len(pairs)} pairs "
            "of this table. ") + "A shared rank: policies the board cannot tell from the first of their group."
    if few:
        text += (f" <b class='fewtext'>Too few episodes</b> for {few} pairs (fewer than {MIN_EPISODES_PER_TASK} "
                 "episodes of a policy on some task): those ranks are not backed by a test.")
    return f"<p class='note'>{text}</p>"


def variant_table_html(records: Sequence[Mapping[str, Any]], kinds: Mapping[str, str], scorer: Any,
                       tasks: Sequence[Sequence[str]], rows: Sequence[Mapping[str, Any]],
                       styles: Mapping[str, tuple[str, str]]) -> str:
    """Per variant (task) and policy: the IQM of its episode scores, its fail rate and the median time to G over
    the lower bound (episodes that reached G; "-" where none did), in the ranked rows' order. A variant with fewer
    than ``MIN_EPISODES_PER_TASK`` episodes says so in its header."""
    from swarm_env.evaluation.scores import _iqm_rows

    by: dict[tuple[str, str, str], list[Mapping[str, Any]]] = {}
    for r in records:
        by.setdefault((r["policy"], r["scenario"], r["variant"]), []).append(r)
    heads, subs = [], []
    for t in tasks:
        n = min((len(by.get((r["policy"], *t), [])) for r in rows if by.get((r["policy"], *t))), default=0)
        few = "<br><span class='badge few'>too few episodes</span>" if 0 < n < MIN_EPISODES_PER_TASK else ""
        heads.append(f"<th colspan='3' class='v'>{html.escape(t[1])}<br><small>{html.escape(t[0])}, {n} "
                     f"episodes</small>{few}</th>")
        subs.append("<th class='v'>IQM</th><th>fail</th><th>time / bound</th>")
    out = ["<table class='variants sortable'><thead><tr><th rowspan='2'>policy</th>" + "".join(heads) + "</tr><tr>"
           + "".join(subs) + "</tr></thead><tbody>"]
    for row in rows:
        p = row["policy"]
        cells = []
        for t in tasks:
            recs = sorted(by.get((p, *t), []), key=lambda r: r["episode"])
            if not recs:
                cells.append("<td class='v'>-</td><td>-</td><td>-</td>")
                continue
            kind = kinds[t[0]]
            scores = np.array([scorer.score(r, kind) for r in recs], dtype=float)
            fail = float(np.mean([scorer.failed(r, kind) for r in recs]))
            ratios = [r["time_to_goal_over_lower_bound"] for r in recs
                      if r.get("reached_goal") and r.get("time_to_goal_over_lower_bound")]
            tb = float(np.median(ratios)) if ratios else None
            cells.append(f"<td class='v'>{_fmt(float(_iqm_rows(scores)))}</td><td>{_fmt(fail, '.0%')}</td>"
                         f"<td>{_fmt(tb, '.2f')}</td>")
        out.append(f"<tr><td>{policy_link(p, styles, row.get('policy_label'))}</td>{''.join(cells)}</tr>")
    out.append("</tbody></table>")
    return "".join(out)


# ------------------------------------------------------------------ the summary
def _cell(row: Mapping[str, Any] | None, styles: Mapping[str, tuple[str, str]], versus: str = "") -> str:
    if row is None:
        return "<td>-</td>"
    lo, hi = row["iqm_ci95"]
    fail = row.get("fail_rate")
    fails = f", fails {_fmt(fail, '.0%')}" if fail is not None else ""
    return (f"<td>{policy_link(row['policy'], styles)}<br>IQM {_fmt(row['iqm'])} [{_fmt(lo)}, {_fmt(hi)}]{fails}"
            + (f"<div class='vs'>{versus}</div>" if versus else "") + "</td>")


def _versus(pairs: Sequence[Mapping[str, Any]], policy: str | None, rule: str | None) -> str:
    if policy is None or rule is None:
        return ""
    if policy == rule:
        return "is the strongest rule"
    pair = pair_between(pairs, policy, rule)
    text = verdict_text(pair)
    cls = "few" if pair is not None and pair.get("verdict") == TOO_FEW else (
        "apart" if pair is not None and pair.get("verdict") == TOLD_APART else "tie")
    return f"vs {html.escape(rule)}: <span class='badge {cls}'>{html.escape(text)}</span>"


def summary_rows(result: Mapping[str, Any], sections: Mapping[str, Mapping[str, Any]],
                 pairs_of: Mapping[str, Sequence[Mapping[str, Any]]]) -> list[dict[str, Any]]:
    """Per section (track): the rows of the strongest scripted local rule, the oracle, the best local policy and
    the best learned or submitted policy, the section's pairs and its headroom line (None on a v0 board)."""
    prov = _prov_policies(result)
    out = []
    for name, sec in sections.items():
        v = (result.get("tracks") or {}).get(name) or {}
        local = [r for r in sec["rows"] if "(privileged)" not in r.get("policy_label", "")]
        by = {r["policy"]: r for r in reversed(sec["rows"])}
        headroom = v.get("headroom")
        rule = strongest_rule(local, headroom)
        learned = best_learned_or_submitted(local, prov) or best_learned_or_submitted(sec["rows"], prov)
        oracle = (headroom or {}).get("oracle", "oracle")  # the policy that stands for the track's ceiling
        out.append({"track": name, "rule": by.get(rule) if rule else None, "oracle": by.get(oracle),
                    "best": local[0] if local else None, "learned": by.get(learned) if learned else None,
                    "pairs": list(pairs_of.get(name) or []), "headroom": headroom})
    return out


def summary_html(result: Mapping[str, Any], rows: Sequence[Mapping[str, Any]],
                 styles: Mapping[str, tuple[str, str]]) -> str:
    from swarm_env.evaluation.track_board import headroom_target, target_text

    out = ["<table class='summary'><thead><tr><th>track</th><th>headroom</th><th>strongest scripted local rule</th>"
           "<th>oracle</th><th>best local policy</th><th>best learned or submitted policy</th></tr></thead><tbody>"]
    for s in rows:
        h = s["headroom"]
        rule = s["rule"]["policy"] if s["rule"] else None
        if h is None:
            head = "<td>-<div class='vs'>a v0 board has no headroom line</div></td>"
        elif "not_counted" in h:
            head = (f"<td><span class='badge few'>not counted</span><div class='vs'>{html.escape(h['not_counted'])}"
                    "</div></td>")
        else:
            yes = bool(h.get("has_headroom"))
            gap = (f"oracle - rule: {h['oracle_iqm'] - h['best_scripted_iqm']:+.3f} IQM"
                   if h.get("oracle_iqm") is not None and h.get("best_scripted_iqm") is not None else "")
            head = (f"<td><span class='badge {'apart' if yes else 'tie'}'>{'yes' if yes else 'no'}</span>"
                    f"<div class='vs'>{gap}</div></td>")
        oracle = s["oracle"]
        if oracle is not None and "(privileged)" in oracle.get("policy_label", ""):
            o_vs = "privileged: ranked apart, never tested against local policies"
        else:
            o_vs = _versus(s["pairs"], oracle["policy"] if oracle else None, rule)
        best, learned = s["best"], s["learned"]
        out.append(f"<tr><td><a href='#track-{_slug(s['track'])}'>{html.escape(s['track'])}</a></td>{head}"
                   + _cell(s["rule"], styles) + _cell(oracle, styles, o_vs)
                   + _cell(best, styles, _versus(s["pairs"], best["policy"] if best else None, rule))
                   + _cell(learned, styles, _versus(s["pairs"], learned["policy"] if learned else None, rule))
                   + "</tr>")
    out.append("</tbody></table>")
    targets = [s["headroom"].get("target") for s in rows if s["headroom"] is not None]
    if targets:
        target = next((t for t in targets if t), None) or headroom_target(None)
        out.append(f"<p class='note'>Headroom: yes when {html.escape(target_text(target))} (the board's headroom "
                   "line).</p>")
    return "".join(out)


# ------------------------------------------------------------------ what a track measures
def track_about(result: Mapping[str, Any], track: str) -> str:
    """What a track measures: its suite's description of the track ("" when the suite names none)."""
    from swarm_env.evaluation.suites import SUITES

    suite = SUITES.get(str(result.get("suite", "")))
    return "" if suite is None else str(suite.tracks.get(track, ""))


def track_knobs(result: Mapping[str, Any], track: str) -> dict[str, Any]:
    """The numbers every variant of a track shares (its benchmark version's knobs; {} when it names none)."""
    from swarm_env.evaluation.scenarios import VERSIONS

    suite = str(result.get("suite", ""))
    for version in VERSIONS.values():
        if any(s.name == suite for s in version.suites):
            return dict(version.knobs.get(track) or {})
    return {}


# ------------------------------------------------------------------ policy cards
def _module_summary(module: str) -> str | None:
    """The first sentence of a swarm_env module's docstring, read from its source (nothing is run)."""
    import ast
    import importlib.util

    try:
        spec = importlib.util.find_spec(module)
        origin = spec.origin if spec is not None and spec.has_location else None
        doc = ast.get_docstring(ast.parse(Path(origin).read_text())) if origin else None
    except (ImportError, ValueError, OSError, SyntaxError):
        return None
    if not doc:
        return None
    first = " ".join(doc.split("\n\n", 1)[0].split())
    return first


def _parameters(policy: str, kwargs: Mapping[str, Any]) -> dict[str, Any] | None:
    """The parameters a scripted policy of this package runs with (its ``params`` dataclass, e.g. tuned values),
    built for the default config; None when it has none."""
    import dataclasses
    import warnings

    from swarm_env.config import EnvConfig
    from swarm_env.evaluation.harness import policy_config, resolve_policy

    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # a rule's warnings about its parameters were shown where it ran
            pol = resolve_policy(policy, policy_config(policy, EnvConfig()), **dict(kwargs))
    except (ValueError, ImportError, TypeError):
        return None
    params = getattr(pol, "params", None)
    return dataclasses.asdict(params) if dataclasses.is_dataclass(params) else None


def local_checkpoint(code: Mapping[str, Any]) -> Path | None:
    """The checkpoint a policy's provenance names, on this machine: the recorded path, else the file of the same
    name shipped in this package's checkpoints (a board written on another machine); either only when its SHA-256
    is the recorded one."""
    from swarm_env.provenance import file_sha256

    recorded, sha = code.get("checkpoint"), code.get("checkpoint_sha256")
    if not recorded or not sha:
        return None
    name = Path(str(recorded)).name
    shipped = Path(__file__).resolve().parents[1] / "agents" / "checkpoints"
    for path in (Path(str(recorded)), Path(str(recorded) + ".zip"), shipped / name, shipped / f"{name}.zip"):
        try:
            if path.is_file() and file_sha256(path) == sha:
                return path
        except OSError:
            continue
    try:  # an editable install keeps the learned-policy package outside swarm_env/: ask it where its files are
        from swarm_env.agents.learned import CHECKPOINT_DIR
    except ImportError:
        return None
    for path in (CHECKPOINT_DIR / name, CHECKPOINT_DIR / f"{name}.zip"):
        if path.is_file() and file_sha256(path) == sha:
            return path
    return None


def _checkpoint_metadata(checkpoint: Path | None) -> dict[str, Any] | None:
    if checkpoint is None:
        return None
    try:
        from swarm_env.agents.checkpoint import read_metadata

        return dict(read_metadata(checkpoint))
    except (ImportError, ValueError, OSError):
        return None


def learning_curves(checkpoint: str | None, tracks: Sequence[str]) -> dict[str, Path]:
    """Per track, the learning curve drawn for this checkpoint in the repository's docs
    (``docs/learning_curve_<checkpoint name>_<track>.png``, by ``python -m swarm_env.train.plot RUN --out
    docs/learning_curve_<name>_{track}.png``); empty outside a checkout or when none was drawn."""
    if not checkpoint:
        return {}
    stem = Path(checkpoint).stem
    docs = Path(__file__).resolve().parents[2] / "docs"
    return {t: docs / f"learning_curve_{stem}_{t}.png" for t in tracks
            if (docs / f"learning_curve_{stem}_{t}.png").is_file()}


def _kv_list(d: Mapping[str, Any]) -> str:
    def said(v: Any) -> str:
        return str(v) if isinstance(v, bool | int) else _fmt(v, ".4g")

    return "".join(f"<tr><th>{html.escape(str(k))}</th><td>{html.escape(said(v))}</td></tr>" for k, v in d.items())


def policy_card_html(policy: str, result: Mapping[str, Any], styles: Mapping[str, tuple[str, str]],
                     folder: Path, tracks: Sequence[str]) -> str:
    """One policy's card: what it is (its registered summary), where it comes from (its module's first sentence,
    or the distribution that provides it), what it runs with (keyword arguments, env overrides, parameters; a
    learned policy's training budget, its evaluations during training and its learning curves), its code and
    checkpoint hashes, and whether it is privileged or local."""
    prov = _prov_policies(result).get(policy) or {}
    code = prov.get("code") or {}
    spec = _registered(policy)
    privileged = bool((result.get("privileged") or {}).get(policy))
    learned, submitted = is_learned(policy, _prov_policies(result)), is_submitted(policy, _prov_policies(result))
    kind = "learned" if learned else ("scripted rule" if spec is not None and spec.scripted_local else "reference")
    view = "privileged" if privileged else "local"
    badges = [f"<span class='badge {'few' if privileged else 'apart'}'>{view}</span>",
              f"<span class='badge tie'>{kind}</span>"] + (["<span class='badge few'>submitted</span>"] if submitted
                                                           else [])
    summary = spec.summary if spec is not None and spec.summary else (
        f"a checkpoint file, {policy}" if learned else f"the factory {prov.get('entry_point', policy)}")
    if code.get("distribution") == "swarm_env":
        source = _module_summary(str(code.get("module"))) or "this package"
    else:
        source = (f"the distribution {code.get('distribution')} {code.get('version') or ''} (module "
                  f"{code.get('module')})" if code.get("distribution") else
                  f"the module {code.get('module') or prov.get('entry_point', policy)}, in no installed distribution")
    parts = [f"<div class='card' id='policy-{_slug(policy)}'><h3>{_swatch(policy, styles)}{html.escape(policy)} "
             f"{' '.join(badges)}</h3><p>{html.escape(summary)}</p><p class='src'><b>Source:</b> "
             f"{html.escape(source)}</p><table class='kv'>"
             f"<tr><th>entry point</th><td><code>{html.escape(str(prov.get('entry_point', '-')))}</code></td></tr>"
             f"<tr><th>keyword arguments</th><td><code>{html.escape(json.dumps(prov.get('kwargs') or {}))}</code>"
             "</td></tr>"]
    if prov.get("env_overrides"):
        parts.append(f"<tr><th>env overrides</th><td><code>{html.escape(json.dumps(prov['env_overrides']))}</code>"
                     "</td></tr>")
    sha = code.get("source_sha256")
    parts.append(f"<tr><th>source sha256</th><td><code title='{html.escape(_fmt(sha))}'>{html.escape(_fmt(sha)[:16])}"
                 "</code></td></tr>")
    if "checkpoint" in code:
        parts.append(f"<tr><th>checkpoint</th><td><code>{html.escape(Path(str(code['checkpoint'])).name)}</code> "
                     f"sha256 <code title='{html.escape(_fmt(code.get('checkpoint_sha256')))}'>"
                     f"{html.escape(_fmt(code.get('checkpoint_sha256'))[:16])}</code></td></tr>")
    parts.append("</table>")
    if not learned and code.get("distribution") == "swarm_env":
        params = _parameters(policy, prov.get("kwargs") or {})
        if params:
            parts.append("<details><summary>parameters</summary><table class='kv'>" + _kv_list(params)
                         + "</table></details>")
    ckpt = local_checkpoint(code) if learned else None
    meta = _checkpoint_metadata(ckpt)
    if learned and meta is None:
        parts.append("<p class='note'>Its checkpoint is not on this machine with the recorded hash: no training "
                     "metadata to show.</p>")
    if meta is not None:
        train = meta.get("train") or {}
        budget = {"training steps": train.get("total_steps"), "seed": train.get("seed"),
                  "curriculum stages": len(meta.get("curriculum") or []) or None,
                  "distillation rounds": len(meta.get("distillation") or []) or None,
                  "trained at commit": (meta.get("git_commit") or "")[:12] or None, "created": meta.get("created"),
                  "versions": ", ".join(f"{k} {v}" for k, v in (meta.get("versions") or {}).items()) or None}
        parts.append("<p><b>Training budget</b> (its metadata sidecar): </p><table class='kv'>"
                     + _kv_list({k: v for k, v in budget.items() if v is not None}) + "</table>")
        if meta.get("command"):
            parts.append(f"<p>Retrain: <code>{html.escape(str(meta['command']))}</code></p>")
        evals = meta.get("eval") or {}
        if isinstance(evals, Mapping) and evals:
            rows = "".join(f"<tr><td>{html.escape(str(t))}</td><td>{_fmt(e.get('score_iqm'))}</td>"
                           f"<td>{_fmt(e.get('fail_rate'), '.0%')}</td><td>{_fmt(e.get('episodes'), '.0f')}</td></tr>"
                           for t, e in evals.items() if isinstance(e, Mapping))
            parts.append("<details><summary>its evaluations at the end of training (train split)</summary>"
                         "<table><thead><tr><th>track</th><th>IQM</th><th>fail rate</th><th>episodes</th></tr>"
                         f"</thead><tbody>{rows}</tbody></table></details>")
        curves = learning_curves(str(ckpt), tracks)
        if curves:
            imgs = []
            for t, src in curves.items():
                name = f"curve_{_slug(policy)}_{_slug(t)}.png"
                atomic_write_bytes(folder / name, src.read_bytes())
                imgs.append(f"<figure><img src='{name}' alt='learning curve, {html.escape(t)}' loading='lazy'>"
                            f"<figcaption>{html.escape(t)}: docs/{html.escape(src.name)}</figcaption></figure>")
            parts.append("<details><summary>learning curves</summary><div class='figs'>" + "".join(imgs)
                         + "</div></details>")
        else:
            parts.append("<p class='note'>No learning curve is drawn for this checkpoint "
                         "(<code>python -m swarm_env.train.plot RUN</code> draws one from its training run's logs)."
                         "</p>")
    parts.append("</div>")
    return "".join(parts)


# ------------------------------------------------------------------ glossary, provenance, page
GLOSSARY = (
    ("rank", "Place by IQM score (ties: lower fail rate first). Policies the board cannot tell from the first of "
             "their group share its rank, e.g. 2-5."),
    ("told apart?", "The board's verdict against the first policy of the rank group: yes (Holm-corrected "
                    f"p < {ALPHA} for P(X > Y) = 1/2), tied (not told apart), or too few episodes (fewer than "
                    f"{MIN_EPISODES_PER_TASK} episodes of a policy on some task: not tested)."),
    ("episodes", "Episodes the policy ran on the table's tasks."),
    ("IQM score [95% CI]", "Interquartile mean of the normalised per-episode scores in [0, 1] (1: the bound), with "
                           "its 95 % stratified-bootstrap confidence interval."),
    ("fail rate", "Fraction of episodes that failed the track's task (formation: never reached G; resilience: "
                  "unsafe at the end; transport: not carried)."),
    ("time / bound", "Median time to reach G over the clock-aware lower bound, over the episodes that reached G "
                     "(1: the physical limit)."),
    ("P(X > Y)", "Probability of improvement: the chance that an episode of X scores above one of Y on the same "
                 "task (ties count one half), averaged over the tasks."),
    ("headroom", "Whether the track leaves room above the strongest scripted local rule while the oracle shows "
                 "the task can be done."),
    ("privileged / local", "A local policy acts on its own robot's observation; a privileged one sees more (the "
                           "full state or the whole ring) and is ranked apart."),
)


def glossary_html(extra: Sequence[tuple[str, str]] = ()) -> str:
    items = [*GLOSSARY, *extra]
    return "<dl class='glossary'>" + "".join(f"<dt>{html.escape(k)}</dt><dd>{html.escape(v)}</dd>"
                                              for k, v in items) + "</dl>"


def _figure_glossary(kinds: Sequence[str], rows: Sequence[Mapping[str, Any]]) -> list[tuple[str, str]]:
    """The figure columns of the page's tables, by title, with the row key they show."""
    seen: dict[str, str] = {}
    for kind in kinds:
        for key, title, _ in figure_columns(kind, rows):
            seen.setdefault(title, f"the board's figure {key.replace('_', ' ')} ({kind} tracks)")
    return list(seen.items())


def _provenance_html(prov: Mapping[str, Any]) -> str:
    keys = ("package", "package_version", "git_commit", "git_dirty", "python_version", "numpy_version", "platform",
            "suite")
    head = "".join(f"<tr><th>{html.escape(k)}</th><td>{html.escape(_fmt(prov.get(k)))}</td></tr>"
                   for k in keys if k in prov)
    rows = []
    for name, p in (prov.get("policies") or {}).items():
        code = p.get("code") or {}
        ckpt = code.get("checkpoint_sha256")
        rows.append(
            f"<tr><td>{html.escape(name)}</td><td><code>{html.escape(p.get('entry_point', ''))}</code></td>"
            f"<td>{html.escape(_fmt(code.get('distribution')))} {html.escape(_fmt(code.get('version')))}</td>"
            f"<td><code>{html.escape(_fmt(code.get('source_sha256'))[:16])}</code></td>"
            f"<td><code>{html.escape(_fmt(ckpt)[:16])}</code></td>"
            f"<td><code>{html.escape(json.dumps(p.get('kwargs') or {}, sort_keys=True))}</code></td></tr>")
    policies = ("<table><thead><tr><th>policy</th><th>entry point</th><th>distribution</th><th>source sha256</th>"
                "<th>checkpoint sha256</th><th>kwargs</th></tr></thead><tbody>" + "".join(rows) + "</tbody></table>")
    return f"<table class='kv'>{head}</table><h3>Policies</h3>{policies}"


STYLE = """
body{font:14px/1.45 system-ui,-apple-system,'Segoe UI',sans-serif;margin:24px auto;max-width:1400px;padding:0 16px;
color:#1d232b;background:#fbfbf8}
h1{font-size:22px}h2{font-size:18px;border-bottom:1px solid #ccd;padding-bottom:4px;margin-top:36px}
h3{font-size:15px;margin:6px 0}
table{border-collapse:collapse;margin:8px 0 12px;font-size:13px}th,td{border:1px solid #d5d8de;padding:3px 8px;
text-align:right;vertical-align:top}th{background:#eef0f4}td:nth-child(2),th:nth-child(2){text-align:left}
table.kv th,table.kv td,table.summary td,table.summary th{text-align:left}table.variants td:first-child{text-align:left}
table.variants .v{border-left:2px solid #9aa3b0}tr.g1 td{background:#f1f3f7}
code{font-size:12px}.figs{display:flex;flex-wrap:wrap;gap:16px;align-items:flex-start}
img{max-width:100%;border:1px solid #e0e2e6;background:#fff}.cmd{background:#eef0f4;padding:6px 10px;
font-family:monospace;font-size:12px;overflow-x:auto;white-space:pre}
nav.toc{background:#eef0f4;padding:8px 12px;border-radius:4px}nav.toc a{margin-right:14px;white-space:nowrap}
.sw{display:inline-block;width:10px;height:10px;border-radius:2px;margin-right:5px;vertical-align:baseline}
.badge{display:inline-block;padding:0 6px;border-radius:8px;font-size:12px;white-space:normal}
.badge.tie{background:#fdf1c7}.badge.few{background:#f9d2d0}.badge.apart{background:#d7efd9}
.vs{font-size:12px;color:#444;margin-top:2px}.note{font-size:13px;color:#333}.fewtext{color:#a12a22}
.about{background:#f4f6f0;border-left:4px solid #8fa876;padding:6px 10px}
.cards{display:grid;grid-template-columns:repeat(auto-fill,minmax(420px,1fr));gap:12px}
.card{border:1px solid #d5d8de;border-radius:6px;padding:8px 12px;background:#fff}
.card table{font-size:12px}dl.glossary dt{font-weight:600;margin-top:6px}dl.glossary dd{margin-left:18px}
th.sorted-asc::after{content:' \\25B2'}th.sorted-desc::after{content:' \\25BC'}table.sortable th{cursor:pointer}
"""

SORT_SCRIPT = """
document.querySelectorAll('table.sortable').forEach(function (table) {
  var head = table.tHead.rows[table.tHead.rows.length - 1];
  Array.prototype.forEach.call(head.cells, function (th, col) {
    th.addEventListener('click', function () {
      var offset = table.tHead.rows.length > 1 ? 1 : 0;
      var body = table.tBodies[0], rows = Array.prototype.slice.call(body.rows);
      var desc = !th.classList.contains('sorted-desc');
      Array.prototype.forEach.call(head.cells, function (c) { c.classList.remove('sorted-asc', 'sorted-desc'); });
      th.classList.add(desc ? 'sorted-desc' : 'sorted-asc');
      var key = function (r) {
        var t = r.cells[col + offset] ? r.cells[col + offset].textContent : '';
        var x = parseFloat(t); return isNaN(x) ? t : x;
      };
      rows.sort(function (a, b) {
        var x = key(a), y = key(b), c = (x > y) - (x < y); return desc ? -c : c;
      });
      rows.forEach(function (r) { body.appendChild(r); });
    });
  });
});
"""
"""Click a column's header to sort a table by it (again: the other way)."""


def write_html(result: Mapping[str, Any], out: str | Path, *, animations: bool = True) -> Path:
    """Write the page of a board's result (``leaderboard.json``) into the folder ``out``; returns its index.html.
    ``animations=False`` leaves the GIFs out (they run a few episodes)."""
    from swarm_env.evaluation.colours import policy_styles

    scorer = scorer_of(result)
    sections = sections_of(result, scorer)
    kinds = _kinds(sections)
    overall = overall_of(result, sections)
    records = result["records"]
    prov = _prov_policies(result)
    policy_kwargs = {p: v.get("kwargs") or {} for p, v in prov.items()}
    styles = policy_styles(board_policies(result))
    suite = result.get("suite", "?")
    pairs = {name: section_pairs(result, name, sec, records, kinds, scorer) for name, sec in sections.items()}
    with atomic_folder(out, is_page_file) as folder:
        toc = [("summary", "Summary")] + [(f"track-{_slug(n)}", n) for n in sections]
        multi = [k for k, v in (result.get("overall") or {}).items() if len(v.get("tracks") or []) > 1]
        toc += [(f"overall-{_slug(k)}", f"overall {k}") for k in multi]
        toc += [("poi", "Probability of improvement"), ("policies", "Policy cards"), ("glossary", "Columns"),
                ("provenance", "Provenance")]
        parts = [f"<!doctype html><html lang='en'><head><meta charset='utf-8'><link rel='icon' href='data:,'>"
                 "<meta name='viewport' content='width=device-width, initial-scale=1'><title>swarm_env leaderboard: "
                 f"{html.escape(suite)}</title><style>{STYLE}</style></head><body>",
                 f"<h1>swarm_env leaderboard: suite {html.escape(suite)}"
                 f"{', ' + html.escape(result['split']) + ' split' if result.get('split') else ''}</h1>",
                 f"<p>{len(records)} episodes. Scores in [0, 1] (1: the clock-aware lower bound); IQM with 95% "
                 "stratified-bootstrap confidence intervals. Policies the board cannot tell apart share a rank; "
                 "where it had too few episodes to test, the page says so.</p>",
                 "<nav class='toc' id='contents'><b>Contents:</b> " + "".join(
                     f"<a href='#{a}'>{html.escape(t)}</a>" for a, t in toc) + "</nav>"]
        parts.append("<h2 id='summary'>Summary</h2><p>Per track, the strongest scripted local rule, the oracle, the "
                     "best local policy and the best learned or submitted policy, each with its IQM score and the "
                     "board's verdict against the strongest rule (the probability of improvement P(X &gt; rule), "
                     "Holm-corrected over the track's pairs).</p>")
        parts.append(summary_html(result, summary_rows(result, sections, {n: p[0] for n, p in pairs.items()}),
                                  styles))
        for name, sec in sections.items():
            slug = _slug(name)
            v = (result.get("tracks") or {}).get(name) or {}
            local = [r for r in sec["rows"] if "(privileged)" not in r.get("policy_label", "")]
            priv = [r for r in sec["rows"] if "(privileged)" in r.get("policy_label", "")]
            about = track_about(result, name)
            n_eps = sorted({sum(1 for r in records if (r["scenario"], r["variant"]) == tuple(t)
                                and r["policy"] == (local or sec["rows"])[0]["policy"]) for t in sec["tasks"]})
            eps = "-".join(str(x) for x in (n_eps[0], n_eps[-1]) if n_eps) if len(set(n_eps)) > 1 else \
                str(n_eps[0] if n_eps else 0)
            parts.append(f"<section id='track-{slug}'><h2>{html.escape(name)}</h2>"
                         f"<p class='about'><b>What it measures:</b> {html.escape(about) or 'see the suite'}. "
                         f"<b>Score:</b> {html.escape(sec['kind'])}; {len(sec['tasks'])} tasks (scenario variants: "
                         f"{html.escape(', '.join(t[1] for t in sec['tasks']))}), {eps} "
                         f"episode{'' if eps == '1' else 's'} per task"
                         + (f" <span class='badge few'>too few episodes</span> to test pairs (fewer than "
                            f"{MIN_EPISODES_PER_TASK})" if n_eps and n_eps[0] < MIN_EPISODES_PER_TASK else "")
                         + ".</p>")
            knobs = track_knobs(result, name)
            if knobs:
                parts.append("<p class='note'><b>Knobs every variant shares</b> (x_ideal: a multiple of the ideal "
                             "gap 2&pi;/n; _s: seconds; _rad: radians): " + html.escape(", ".join(
                                 f"{k} {_fmt(x, 'g')}" for k, x in knobs.items())) + "</p>")
            h = v.get("headroom")
            if h and "not_counted" in h:
                parts.append(f"<p class='note'>Left out of the headroom count: {html.escape(h['not_counted'])}</p>")
            parts.append(ranked_table_html(local, pairs[name][0], sec["kind"], styles) + ties_note_html(pairs[name][0]))
            if priv:
                parts.append("<h3>Privileged policies, ranked among themselves</h3>"
                             + ranked_table_html(priv, pairs[name][1], sec["kind"], styles))
            if v.get("not_run"):
                parts.append(f"<p class='note'>Not run: {html.escape(', '.join(v['not_run']))}, so not ranked "
                             "here.</p>")
                if v.get("partial_rows"):
                    labels = ", ".join(t[1] for t in v.get("partial_tasks") or [])
                    parts.append(f"<p class='note'>On the variants every policy ran ({html.escape(labels)}), not "
                                 "ranked:</p>" + ranked_table_html(v["partial_rows"], [], sec["kind"], styles))
            parts.append("<details open><summary><b>Per variant</b>: IQM, fail rate, median time / bound</summary>"
                         + variant_table_html(records, kinds, scorer, sec["tasks"], sec["rows"], styles)
                         + "</details>")
            figs = [f"<img src='profile_{slug}.png' alt='performance profiles, {html.escape(name)}'>"]
            plot_profile(records, kinds, scorer, sec, name, folder / f"profile_{slug}.png", styles)
            pair = animation_pair(sec["rows"], h, prov) if animations else []
            if pair:
                task = min(sec["tasks"], key=lambda t: _slots(t))
                seed = next(r["seed"] for r in records if (r["scenario"], r["variant"]) == tuple(task))
                atomic_write_bytes(folder / f"anim_{slug}.gif", animation_gif(pair, task, seed, policy_kwargs))
                figs.append(f"<figure><img src='anim_{slug}.gif' alt='episode animation, {html.escape(name)}'>"
                            f"<figcaption>{html.escape(' | '.join(pair))} on {html.escape(task[0])} "
                            f"({html.escape(task[1])}), seed {seed}, first {ANIMATION_SECONDS:g} s</figcaption>"
                            "</figure>")
            parts.append(f"<div class='figs'>{''.join(figs)}</div></section>")
        for kind in multi:
            v = result["overall"][kind]
            local = [r for r in overall[kind]["rows"] if "(privileged)" not in r.get("policy_label", "")]
            parts.append(f"<h2 id='overall-{_slug(kind)}'>Overall, {html.escape(kind)} score</h2>"
                         f"<p>{len(overall[kind]['tasks'])} tasks of the tracks {html.escape(', '.join(v['tracks']))}, "
                         "each weighing the same.</p>" + ranked_table_html(local, v.get("pairs") or [], kind, styles)
                         + ties_note_html(v.get("pairs") or []))
            priv = [r for r in overall[kind]["rows"] if "(privileged)" in r.get("policy_label", "")]
            if priv:
                parts.append("<h3>Privileged policies, ranked among themselves</h3>"
                             + ranked_table_html(priv, v.get("privileged_pairs") or [], kind, styles))
            if v.get("missing"):
                parts.append("<p class='note'>Not ranked here, missing tasks: " + html.escape("; ".join(
                    f"{p} ({len(m)} of {len(v['tasks'])})" for p, m in v["missing"].items())) + ".</p>")
        parts.append("<h2 id='poi'>Probability of improvement</h2><p>P(X &gt; Y): the chance that an episode of the "
                     "row policy scores above one of the column policy on the same task (ties count one half), "
                     "averaged over the tasks; from the board's pairs. Bold: told apart (Holm-corrected); grey: too "
                     "few episodes to compare.</p><div class='figs'>")
        for kind, v in overall.items():
            local = [r["policy"] for r in v["rows"] if "(privileged)" not in r.get("policy_label", "")]
            if "overall" in result:
                kind_pairs = list(result["overall"][kind].get("pairs") or [])
            else:
                kind_pairs = next(iter(pairs.values()))[0]
            if len(local) < 2:
                continue
            m, verdicts = poi_from_pairs(kind_pairs, local)
            if not np.isfinite(m).any():
                parts.append(f"<p class='note'>{html.escape(kind)} tasks: <span class='badge few'>too few "
                             "episodes</span> to compare any pair, so no matrix is drawn.</p>")
                continue
            plot_poi(m, verdicts, local, f"P(row > column), {kind} tasks", folder / f"poi_{_slug(kind)}.png")
            parts.append(f"<img src='poi_{_slug(kind)}.png' alt='probability of improvement, {html.escape(kind)}'>")
        parts.append("</div>")
        parts.append("<h2 id='policies'>Policy cards</h2><div class='cards'>" + "".join(
            policy_card_html(p, result, styles, folder, list(sections)) for p in board_policies(result)) + "</div>")
        all_rows = [r for sec in sections.values() for r in sec["rows"]]
        parts.append("<h2 id='glossary'>Columns</h2>"
                     + glossary_html(_figure_glossary(sorted({s["kind"] for s in sections.values()}), all_rows)))
        parts.append("<h2 id='provenance'>Provenance</h2><p>Regenerate the board (and this page, with "
                     "<code>--html</code>) with:</p>"
                     f"<div class='cmd'>{html.escape(result.get('command', ''))}</div>"
                     + _provenance_html(result.get("provenance") or {}))
        parts.append(f"<script>{SORT_SCRIPT}</script></body></html>\n")
        atomic_write_text(folder / "index.html", "\n".join(parts))
    return Path(out) / "index.html"


def _slots(task: Sequence[str]) -> int:
    from swarm_env.evaluation.scenarios import get_scenario

    return dict(get_scenario(task[0]).configs())[task[1]].n_slots


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m swarm_env.evaluation.html", description=__doc__.splitlines()[0])
    p.add_argument("board", help="a board's leaderboard.json")
    p.add_argument("out", help="folder for index.html and its images (replaced as a whole)")
    p.add_argument("--no-animations", action="store_true", help="leave the GIFs out")
    args = p.parse_args(argv)
    text = read_text_file(args.board, "board")
    if text is None:
        print(f"error: {args.board} does not exist", file=sys.stderr)
        return 2
    path = write_html(json.loads(text), args.out, animations=not args.no_animations)
    print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
