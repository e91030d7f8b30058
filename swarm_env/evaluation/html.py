"""A leaderboard as a static web page: ``swarm-env leaderboard ... --html DIR``, or from a board already written,
``python -m swarm_env.evaluation.html leaderboard/v1-quick/leaderboard.json DIR``.

The page is made from ``leaderboard.json`` alone (the board's result: its tables, records and provenance) and needs
no network to be viewed: one ``index.html`` with its style inline, and beside it only files it names:

- each track's table (for a v0 board, the one ranked table) with 95 % confidence intervals: the IQM of the
  normalised episode scores with its stratified-bootstrap CI (``swarm_env.evaluation.scores``; a v0 board's episodes
  are scored as formation, lower bound / time to goal);
- per track, the performance profiles (fraction of episodes with score > tau, with 95 % bands), ``profile_*.png``;
- the probability-of-improvement matrix over the board's tasks (P(row > column), ``poi.png``);
- per track, a short animation (``anim_*.gif``) of one episode of its first task (the one with the fewest robots),
  the best-ranked learned policy beside the best-ranked scripted one;
- the command that regenerates the board, and its provenance (package, commit, each policy's entry point,
  distribution version and code hashes).

The folder is written as one set (``swarm_env.io.atomic_folder``) and holds nothing else.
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
from swarm_env.io import atomic_folder, atomic_savefig, atomic_write_bytes, atomic_write_text, read_text_file

ANIMATION_SECONDS = 12.0
"""Simulated seconds an animation shows."""
ANIMATION_FPS = 4
"""Frames per simulated second of an animation (its playback speed is real time x 2)."""
FRAME_PX = 220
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


def plot_profile(records, kinds, scorer, section: Mapping[str, Any], title: str, path: Path) -> None:
    """The performance profiles of one track's ranked policies, with 95 % bands."""
    from swarm_env.evaluation.scores import performance_profile

    plt = _plt()
    fig, ax = plt.subplots(figsize=(5.2, 3.6))
    taus = np.linspace(0.0, 1.0, 101)
    for k, row in enumerate(section["rows"]):
        scores = _scores(records, kinds, section["tasks"], row["policy"], scorer)
        if not any(scores):
            continue
        prof, lo, hi = performance_profile([s for s in scores if s], taus)
        colour = plt.get_cmap("tab10")(k % 10)
        ax.plot(taus, prof, label=row.get("policy_label", row["policy"]), color=colour, lw=1.5)
        ax.fill_between(taus, lo, hi, color=colour, alpha=0.15, lw=0)
    ax.set(title=f"{title}: performance profiles", xlabel="normalised score tau", ylabel="fraction of episodes > tau",
           xlim=(0, 1), ylim=(0, 1.02))
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, ncol=2)
    fig.tight_layout()
    atomic_savefig(fig, path, dpi=100)
    plt.close(fig)


def poi_matrix(records, kinds, scorer, tasks: Sequence[tuple[str, str]], policies: Sequence[str]) -> np.ndarray:
    """P(row policy > column policy) over ``tasks`` (NaN on the diagonal and where no task has both)."""
    from swarm_env.evaluation.scores import probability_of_improvement

    scores = {p: _scores(records, kinds, tasks, p, scorer) for p in policies}
    m = np.full((len(policies), len(policies)), np.nan)
    for i, x in enumerate(policies):
        for j, y in enumerate(policies):
            if i != j:
                try:
                    m[i, j] = probability_of_improvement(scores[x], scores[y])[0]
                except ValueError:  # no task with episodes of both
                    pass
    return m


def plot_poi(m: np.ndarray, policies: Sequence[str], title: str, path: Path) -> None:
    plt = _plt()
    size = 1.6 + 0.55 * len(policies)
    fig, ax = plt.subplots(figsize=(size + 1.2, size))
    im = ax.imshow(m, vmin=0, vmax=1, cmap="RdBu")
    for i in range(len(policies)):
        for j in range(len(policies)):
            if np.isfinite(m[i, j]):
                ax.text(j, i, f"{m[i, j]:.2f}", ha="center", va="center", fontsize=7,
                        color="white" if abs(m[i, j] - 0.5) > 0.3 else "black")
    ax.set_xticks(range(len(policies)), policies, rotation=45, ha="right", fontsize=8)
    ax.set_yticks(range(len(policies)), policies, fontsize=8)
    ax.set(title=title, xlabel="Y", ylabel="X")
    fig.colorbar(im, ax=ax, fraction=0.046, pad=0.04)
    fig.tight_layout()
    atomic_savefig(fig, path, dpi=100)
    plt.close(fig)


def is_learned(policy: str) -> bool:
    """A learned policy: a checkpoint file, or one whose entry point is in the learned-policy package."""
    from swarm_env.policies import is_checkpoint_name, policy_spec

    if is_checkpoint_name(policy):
        return True
    spec = policy_spec(policy)
    return spec is not None and spec.entry_point.startswith("swarm_env.agents")


def animation_pair(rows: Sequence[Mapping[str, Any]]) -> list[str]:
    """The best-ranked learned policy and the best-ranked scripted one (either may be missing)."""
    learned = [r["policy"] for r in rows if is_learned(r["policy"])]
    scripted = [r["policy"] for r in rows if not is_learned(r["policy"])]
    return learned[:1] + scripted[:1]


def _frames(policy: str, scenario_id: str, variant: str, seed: int, kwargs: Mapping[str, Any]) -> list[np.ndarray]:
    from swarm_env.core import make_core
    from swarm_env.evaluation.harness import episode_plan, policy_config, resolve_policy
    from swarm_env.evaluation.scenarios import get_scenario
    from swarm_env.render import Renderer
    from swarm_env.rollout import rollout

    sc = get_scenario(scenario_id)
    cfg = dict(sc.configs())[variant]
    cfg = policy_config(policy, cfg)
    pol = resolve_policy(policy, cfg, **dict(kwargs))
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


def _fmt(x: Any, spec: str = ".3f") -> str:
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "-"
    return format(x, spec) if checks.is_real(x) else str(x)


def _table_html(rows: Sequence[Mapping[str, Any]]) -> str:
    extra = [k for k in ("success_rate", "goal_rate", "fail_rate", "time_to_goal_median_s", "time_over_bound_median",
                         "safe_rate_failures", "recovery_median_s") if any(k in r for r in rows)]
    head = "".join(f"<th>{html.escape(k.replace('_', ' '))}</th>" for k in extra)
    out = [f"<table><thead><tr><th>rank</th><th>policy</th><th>episodes</th><th>IQM score [95% CI]</th>{head}"
           "</tr></thead><tbody>"]
    for r in rows:
        lo, hi = r["iqm_ci95"]
        cells = "".join(f"<td>{_fmt(r.get(k))}</td>" for k in extra)
        out.append(f"<tr><td>{_fmt(r.get('rank'), 'd')}</td><td>{html.escape(r.get('policy_label', r['policy']))}</td>"
                   f"<td>{r['episodes']}</td><td>{_fmt(r['iqm'])} [{_fmt(lo)}, {_fmt(hi)}]</td>{cells}</tr>")
    out.append("</tbody></table>")
    return "".join(out)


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
body{font:14px/1.45 system-ui,-apple-system,'Segoe UI',sans-serif;margin:24px auto;max-width:1100px;padding:0 16px;
color:#1d232b;background:#fbfbf8}
h1{font-size:22px}h2{font-size:18px;border-bottom:1px solid #ccd;padding-bottom:4px;margin-top:32px}
table{border-collapse:collapse;margin:8px 0 12px;font-size:13px}th,td{border:1px solid #d5d8de;padding:3px 8px;
text-align:right}th{background:#eef0f4}td:nth-child(2),th:nth-child(2){text-align:left}
table.kv th,table.kv td{text-align:left}code{font-size:12px}.figs{display:flex;flex-wrap:wrap;gap:16px;
align-items:flex-start}img{max-width:100%;border:1px solid #e0e2e6;background:#fff}.cmd{background:#eef0f4;
padding:6px 10px;font-family:monospace;font-size:12px;overflow-x:auto;white-space:pre}
"""


def write_html(result: Mapping[str, Any], out: str | Path, *, animations: bool = True) -> Path:
    """Write the page of a board's result (``leaderboard.json``) into the folder ``out``; returns its index.html.
    ``animations=False`` leaves the GIFs out (they run a few episodes)."""
    scorer = scorer_of(result)
    sections = sections_of(result, scorer)
    kinds = _kinds(sections)
    overall = overall_of(result, sections)
    records = result["records"]
    policy_kwargs = {p: v.get("kwargs") or {} for p, v in (result.get("provenance", {}).get("policies") or {}).items()}
    suite = result.get("suite", "?")
    with atomic_folder(out, is_page_file) as folder:
        parts = [f"<!doctype html><html lang='en'><head><meta charset='utf-8'><link rel='icon' href='data:,'>"
                 "<title>swarm_env leaderboard: "
                 f"{html.escape(suite)}</title><style>{STYLE}</style></head><body>",
                 f"<h1>swarm_env leaderboard: suite {html.escape(suite)}"
                 f"{', ' + html.escape(result['split']) + ' split' if result.get('split') else ''}</h1>",
                 f"<p>{len(records)} episodes. Scores in [0, 1] (1: the clock-aware lower bound); IQM with 95% "
                 "stratified-bootstrap confidence intervals. Regenerate the board (and this page, with "
                 "<code>--html</code>) with:</p>",
                 f"<div class='cmd'>{html.escape(result.get('command', ''))}</div>"]
        for name, sec in sections.items():
            slug = _slug(name)
            parts.append(f"<h2 id='{slug}'>{html.escape(name)}</h2><p>score: {html.escape(sec['kind'])}; "
                         f"{len(sec['tasks'])} tasks (scenario variants).</p>")
            parts.append(_table_html(sec["rows"]))
            figs = [f"<img src='profile_{slug}.png' alt='performance profiles, {html.escape(name)}'>"]
            plot_profile(records, kinds, scorer, sec, name, folder / f"profile_{slug}.png")
            pair = animation_pair(sec["rows"]) if animations else []
            if pair:
                task = min(sec["tasks"], key=lambda t: _slots(t))
                seed = next(r["seed"] for r in records if (r["scenario"], r["variant"]) == tuple(task))
                atomic_write_bytes(folder / f"anim_{slug}.gif", animation_gif(pair, task, seed, policy_kwargs))
                figs.append(f"<figure><img src='anim_{slug}.gif' alt='episode animation, {html.escape(name)}'>"
                            f"<figcaption>{html.escape(' | '.join(pair))} on {html.escape(task[0])} "
                            f"({html.escape(task[1])}), seed {seed}, first {ANIMATION_SECONDS:g} s</figcaption>"
                            "</figure>")
            parts.append(f"<div class='figs'>{''.join(figs)}</div>")
        if "overall" in result:
            for kind, v in overall.items():
                parts.append(f"<h2 id='overall-{_slug(kind)}'>Overall, {html.escape(kind)} score</h2>"
                             f"<p>{len(v['tasks'])} tasks, each weighing the same.</p>" + _table_html(v["rows"]))
        parts.append("<h2 id='poi'>Probability of improvement</h2><p>P(X &gt; Y): the chance that an episode of the "
                     "row policy scores above one of the column policy on the same task (ties count one half), "
                     "averaged over the tasks of each score kind.</p><div class='figs'>")
        for kind, v in overall.items():
            policies = [r["policy"] for r in v["rows"]]
            m = poi_matrix(records, kinds, scorer, v["tasks"], policies)
            plot_poi(m, policies, f"P(row > column), {kind} tasks", folder / f"poi_{_slug(kind)}.png")
            parts.append(f"<img src='poi_{_slug(kind)}.png' alt='probability of improvement, {html.escape(kind)}'>")
        parts.append("</div>")
        parts.append("<h2 id='provenance'>Provenance</h2>" + _provenance_html(result.get("provenance") or {}))
        parts.append("</body></html>\n")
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
