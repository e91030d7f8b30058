"""The web leaderboard: what the page says (a summary first, shared ranks where the board cannot tell policies
apart, "too few episodes" where it could not test, per-variant tables, policy cards, one colour per policy), and the
page in a real headless Chromium (Debian's ``chromium``, installed by ``make test``): no console error, no request
off the machine, every image loaded, every navigation link resolved, the summary above the first track. Chromium is
driven through its DevTools protocol (``tests/devtools.py``: a small websocket client on the standard library). The
browser tests fail, not skip, when Chromium cannot start.

Most pages here are drawn from the committed quick v1 board (``leaderboard/v1-quick/leaderboard.json``) cut down to
a few policies, without animations; one tiny board is run for the animation."""

from __future__ import annotations

import base64
import io
import json
import re
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest

from swarm_env.evaluation import suites
from swarm_env.evaluation.colours import PALETTE, cielab, policy_styles
from swarm_env.evaluation.html import (
    animation_pair,
    board_policies,
    is_page_file,
    pair_between,
    rank_groups,
    scorer_of,
    write_html,
)
from tests.devtools import CHROMIUM_FLAGS, chromium, open_chromium

ROOT = Path(__file__).resolve().parents[1]
QUICK_V1 = ROOT / "leaderboard" / "v1-quick" / "leaderboard.json"
KEEP = ["tuned_precision", "tuned_bodies", "faultaware", "ppo", "midpoint", "hold", "oracle", "alg1"]
"""The policies of the cut-down committed board (the strongest rules, the learned policy, floors, privileged)."""



@pytest.fixture(scope="module")
def browser(tmp_path_factory):
    with open_chromium(tmp_path_factory.mktemp("chromium-profile"), 1280, 1800) as tools:
        yield tools


def cut_board(result: dict, keep: list[str]) -> dict:
    """A board's result with only the policies ``keep`` (their rows in the board's order, the pairs among them)."""
    keep_set = set(keep)
    rows = lambda rs: [r for r in rs or [] if r["policy"] in keep_set]  # noqa: E731
    pairs = lambda ps: [p for p in ps or [] if p["x"] in keep_set and p["y"] in keep_set]  # noqa: E731

    def table(v: dict) -> dict:
        out = {**v, "rows": rows(v["rows"]), "privileged_rows": rows(v.get("privileged_rows")),
               "pairs": pairs(v.get("pairs")), "privileged_pairs": pairs(v.get("privileged_pairs"))}
        if "partial_rows" in v:
            out["partial_rows"] = rows(v["partial_rows"])
        if "missing" in v:
            out["missing"] = {p: m for p, m in v["missing"].items() if p in keep_set}
        return out

    prov = result["provenance"]
    return {**result, "records": [r for r in result["records"] if r["policy"] in keep_set],
            "tracks": {t: table(v) for t, v in result["tracks"].items()},
            "overall": {k: table(v) for k, v in result["overall"].items()},
            "privileged": {p: f for p, f in result["privileged"].items() if p in keep_set},
            "provenance": {**prov, "policies": {p: v for p, v in prov["policies"].items() if p in keep_set}}}


@pytest.fixture(scope="module")
def board():
    full = json.loads(QUICK_V1.read_text())
    keep = KEEP + sorted({v["headroom"]["best_scripted"] for v in full["tracks"].values()} - set(KEEP))
    return cut_board(full, keep)


@pytest.fixture(scope="module")
def cut_page(tmp_path_factory, board):
    """The page of the cut-down committed quick v1 board, without animations."""
    index = write_html(board, tmp_path_factory.mktemp("cut") / "site", animations=False)
    return index, index.read_text()


@pytest.fixture(scope="module")
def page(tmp_path_factory):
    """A tiny board (one episode per variant, two scripted policies) and its page, with its animation."""
    root = tmp_path_factory.mktemp("board")
    result = suites.run_leaderboard("quick", root / "board", policies=["alg2", "hold"], episodes=1, progress=False)
    index = write_html(result, root / "site")
    return index, result


def _section(text: str, track: str) -> str:
    start = text.index(f"<section id='track-{track}'>")
    return text[start:text.index("</section>", start)]


def _table_rows(fragment: str, cls: str) -> list[list[str]]:
    """The body rows of the first table of class ``cls`` in ``fragment``, each as its cells' text."""
    start = fragment.index(f"<table class='{cls}")
    body = fragment[fragment.index("<tbody>", start):fragment.index("</tbody>", start)]
    return [[re.sub(r"<[^>]+>", "", c).strip() for c in re.findall(r"<td[^>]*>(.*?)</td>", tr)]
            for tr in re.findall(r"<tr[^>]*>(.*?)</tr>", body)]


def test_the_page_is_self_contained(page):
    index, result = page
    text = index.read_text()
    assert not re.search(r"""(src|href)=['"](https?:)?//""", text), "the page must name no network resource"
    srcs = re.findall(r"src='([^']+)'", text)
    assert srcs and all((index.parent / s).is_file() for s in srcs)
    assert all(is_page_file(p.name) for p in index.parent.iterdir())
    assert {"profile_all-scenarios.png", "anim_all-scenarios.gif"} <= set(srcs)
    assert result["command"] in text.replace("&#x27;", "'").replace("&quot;", '"')
    for p in ("alg2", "hold"):
        assert f"<a href='#policy-{p}'>{p}</a>" in text and f"id='policy-{p}'" in text
    assert "source sha256" in text and result["provenance"]["git_commit"] in text
    assert "alg2 on " in text  # the animation's caption: the strongest scripted rule (no learned one ran)
    assert "too few episodes" in text  # one episode a task: the page says the ranks are not tested


def test_the_summary_comes_first_with_a_row_per_track_and_the_boards_verdicts(cut_page, board):
    _, text = cut_page
    assert text.index("<h2 id='summary'>") < text.index("<section id='track-")
    summary = text[text.index("<table class='summary'>"):text.index("</table>", text.index("<table class='summary'>"))]
    assert re.findall(r"<a href='#track-([a-z0-9-]+)'>", summary) == list(board["tracks"])
    assert any(q["x"] != "ppo" and "ppo" in (q["x"], q["y"]) and q["verdict"] != "too few episodes"
               for v in board["tracks"].values() for q in v["pairs"])  # some verdict is read the other way round
    for track, v in board["tracks"].items():
        row = summary[summary.index(f"<a href='#track-{track}'>"):]
        row = row[:row.index("</tr>")]
        rule = v["headroom"]["best_scripted"]
        assert f"<a href='#policy-{rule.replace('_', '-')}'>{rule}</a>" in row
        raw = next((q for q in v["pairs"] if {q["x"], q["y"]} == {"ppo", rule}), None)
        if raw is None:
            continue
        if raw["verdict"] == "too few episodes":
            assert "too few episodes" in row
        else:  # the board's own verdict, oriented as P(ppo > rule), with its Holm-corrected p-value
            said = "told apart" if raw["verdict"] == "distinct" else "tied: cannot be told apart"
            pair = raw if raw["x"] == "ppo" else {**raw, "p": 1 - raw["p"], "ci95": [1 - raw["ci95"][1],
                                                                                  1 - raw["ci95"][0]]}
            lo, hi = pair["ci95"]
            assert f"vs {rule}: <span class='badge" in row
            assert f"{said} (P = {pair['p']:.2f} [{lo:.2f}, {hi:.2f}], Holm p = {pair['p_holm']:.3g})" in row


def test_ranks_are_shared_where_the_board_cannot_tell_policies_apart(cut_page, board):
    _, text = cut_page
    prec = _table_rows(_section(text, "precision"), "ranked")
    pol = [r[1] for r in prec]
    assert pol == [r["policy"] for r in board["tracks"]["precision"]["rows"]]
    verdict = pair_between(board["tracks"]["precision"]["pairs"], pol[0], pol[1])["verdict"]
    assert verdict == "not distinct"  # the committed board: its two best cannot be told apart
    assert prec[0][0] == prec[1][0] and prec[0][0].startswith("1-") and prec[1][2] == "tied"
    # one episode a variant on scale: every pair untested, one shared rank, and the page says why
    scale = _table_rows(_section(text, "scale"), "ranked")
    assert len({r[0] for r in scale}) == 1 and all(r[2] == "too few episodes" for r in scale)
    assert "too few episodes" in _section(text, "scale").split("<table", 1)[0]  # in the track's opening too


def test_rank_groups_follow_the_groups_first_policy_not_a_chain_of_neighbours():
    def pair(x, y, verdict):
        return {"x": x, "y": y, "p": 0.6, "ci95": [0.4, 0.8], "p_holm": 0.5, "verdict": verdict}

    rows = [{"policy": p} for p in "ABCDE"]
    pairs = [pair("A", "B", "not distinct"), pair("A", "C", "distinct"), pair("B", "C", "not distinct"),
             pair("A", "D", "distinct"), pair("B", "D", "distinct"), pair("C", "D", "too few episodes"),
             pair("A", "E", "distinct"), pair("B", "E", "distinct"), pair("C", "E", "distinct"),
             pair("D", "E", "distinct")]
    groups = rank_groups(rows, pairs)
    # B ties A; C ties B but not A, so it leads a group of its own (a chain would put A, B, C, D in one)
    assert [g["rank"] for g in groups] == ["1-2", "1-2", "3-4", "3-4", "5"]
    assert [g["status"] for g in groups] == ["tied", "tied", "too few episodes", "too few episodes", ""]
    assert [g["rank"] for g in rank_groups(rows, [])] == ["1", "2", "3", "4", "5"]  # no pairs: no groups


def test_pair_between_reads_a_pair_either_way_round():
    pairs = [{"x": "A", "y": "B", "p": 0.8, "ci95": [0.7, 0.95], "p_holm": 0.01, "verdict": "distinct"}]
    assert pair_between(pairs, "A", "B")["p"] == 0.8
    back = pair_between(pairs, "B", "A")
    assert back["p"] == pytest.approx(0.2) and back["ci95"] == pytest.approx([0.05, 0.3])
    assert pair_between(pairs, "A", "C") is None


def test_the_per_variant_table_shows_each_variants_iqm_fail_rate_and_time_over_bound(cut_page, board):
    from scipy.stats import trim_mean

    _, text = cut_page
    sec = _section(text, "precision")
    tasks = board["tracks"]["precision"]["tasks"]
    table = sec[sec.index("<table class='variants"):]
    for _, variant in tasks:
        assert f"<th colspan='3' class='v'>{variant}<br>" in table
    rows = {r[0]: r[1:] for r in _table_rows(sec, "variants")}
    scorer = scorer_of(board)
    for k, (scenario, variant) in enumerate(tasks):
        recs = [r for r in board["records"] if r["policy"] == "ppo" and (r["scenario"], r["variant"]) ==
                (scenario, variant)]
        scores = [scorer.score(r, "formation") for r in recs]
        fails = np.mean([scorer.failed(r, "formation") for r in recs])
        ratios = [r["time_to_goal_over_lower_bound"] for r in recs if r["reached_goal"]]
        assert rows["ppo"][3 * k:3 * k + 3] == [f"{trim_mean(scores, 0.25):.3f}", f"{fails:.0%}",
                                                f"{np.median(ratios):.2f}"]


def test_every_policy_keeps_one_colour_on_the_whole_page(cut_page, board):
    _, text = cut_page
    order = board_policies(board)
    seen: dict[str, set[str]] = {}
    for colour, policy in re.findall(r"<span class='sw' style='background:(#[0-9a-f]{6})'></span><a "
                                     r"href='#policy-[a-z0-9-]+'>([^<(]+?)(?: \(privileged\))?</a>", text):
        seen.setdefault(policy, set()).add(colour)
    assert set(seen) >= {"ppo", "midpoint", "oracle"}
    for policy, colours in seen.items():  # one colour everywhere, the board's k-th policy the palette's k-th
        assert colours == {PALETTE[order.index(policy)]}, policy


def test_the_palette_has_24_distinct_colours():
    lab = cielab(PALETTE)
    d = np.linalg.norm(lab[:, None] - lab[None], axis=-1)
    np.fill_diagonal(d, np.inf)
    assert len(PALETTE) == 24 and d.min() >= 25  # Delta E 1976
    styles = policy_styles([f"p{k}" for k in range(48)])
    assert len(set(styles.values())) == 48  # past 24: the colours again, another line style


def test_every_policy_has_a_card_with_its_source_parameters_and_hashes(cut_page, board):
    _, text = cut_page
    cards = {m.group(1): m.group(2) for m in re.finditer(r"<div class='card' id='policy-([a-z0-9-]+)'>(.*?)"
                                                          r"</div>(?=<div class='card'|</div>)", text, re.S)}
    assert set(cards) == {p.replace("_", "-") for p in board_policies(board)}
    prov = board["provenance"]["policies"]
    ppo = cards["ppo"]
    assert prov["ppo"]["code"]["checkpoint_sha256"][:16] in ppo and "learned" in ppo and "local" in ppo
    sidecar = json.loads((Path(__file__).resolve().parents[1] / "agents" / "checkpoints" / "ppo.json").read_text())
    steps = sidecar["train"]["total_steps"]
    assert "training steps" in ppo and f">{steps}<" in ppo  # the budget, from the checkpoint's metadata
    assert "python -m swarm_env.train.ppo" in ppo  # how to retrain it
    assert "learning curve" in ppo
    assert "privileged" in cards["alg1"] and "paper" in cards["midpoint"].lower()
    assert "parameters" in cards["tuned-precision"] and "window" in cards["tuned-precision"]
    for name, card in cards.items():
        assert "Source:" in card and "source sha256" in card, name


def test_the_animation_shows_the_best_learned_or_submitted_policy_beside_the_strongest_rule():
    rows = [{"policy": p} for p in ("oracle", "tuned_precision", "ppo", "alg2", "mine.pol:Spread")]
    assert animation_pair(rows) == ["mine.pol:Spread", "tuned_precision"]  # a submitted policy first
    assert animation_pair(rows[:4]) == ["ppo", "tuned_precision"]  # else the learned one
    assert animation_pair(rows[:4], {"best_scripted": "alg2"}) == ["ppo", "alg2"]  # the board's strongest rule
    assert animation_pair([{"policy": "runs/x.zip"}, {"policy": "ppo"}]) == ["runs/x.zip"]  # a checkpoint file
    assert animation_pair([{"policy": "hold"}]) == ["hold"]


def _js(browser, expression: str):
    return browser.evaluate(expression)


def _check_page_in_browser(browser, index, tmp_path):
    browser.open(index.as_uri())
    errors = [e for e in browser.events if e.get("method") == "Runtime.exceptionThrown"
              or (e.get("method") == "Runtime.consoleAPICalled" and e["params"]["type"] in ("error", "assert"))
              or (e.get("method") == "Log.entryAdded" and e["params"]["entry"]["level"] == "error")
              or e.get("method") == "Network.loadingFailed"]
    assert not errors, errors
    requested = [e["params"]["request"]["url"] for e in browser.events
                 if e.get("method") == "Network.requestWillBeSent"]
    assert requested and all(u.startswith("file://") for u in requested), requested
    # every image loads (lazy ones too: each is brought into view first)
    images = _js(browser, "Array.from(document.images).map(i => (i.loading = 'eager', i.getAttribute('src')))")
    probe = "Array.from(document.images).map(i => [i.getAttribute('src'), i.complete, i.naturalWidth])"
    deadline = time.monotonic() + 20.0  # a poll, not a fixed wait: a loaded machine takes longer
    while True:
        loaded = _js(browser, probe)
        if all(done and width > 0 for _, done, width in loaded) or time.monotonic() > deadline:
            break
        time.sleep(0.05)
    assert len(loaded) == len(images) >= 2 and all(done and width > 0 for _, done, width in loaded), loaded
    # every navigation link names an element of the page
    links = _js(browser, "Array.from(document.querySelectorAll('a[href^=\"#\"]')).map(a => [a.getAttribute('href'), "
                         "!!document.getElementById(a.getAttribute('href').slice(1))])")
    assert links and all(ok for _, ok in links), [h for h, ok in links if not ok]
    assert _js(browser, "Array.from(document.querySelectorAll('nav.toc a')).length") >= 5
    # the summary is above the first track, and its table is on the first screen
    tops = _js(browser, "[document.getElementById('summary').getBoundingClientRect().top, "
                        "document.querySelector('section').getBoundingClientRect().top, "
                        "document.querySelector('table').getBoundingClientRect().top]")
    assert tops[0] < tops[1] and tops[2] < 1000, tops
    shot = base64.b64decode(browser.call("Page.captureScreenshot", format="png")["data"])
    from PIL import Image

    img = Image.open(io.BytesIO(shot)).convert("L")
    w, h = img.size
    band = img.crop((0, int(tops[2]), w, min(h, int(tops[2]) + 120)))
    lo, hi = band.getextrema()
    assert hi - lo > 100, "the table's rows should show as dark text on a light page"
    (tmp_path / "screenshot.png").write_bytes(shot)
    return links


def test_the_page_loads_in_headless_chromium_with_no_error_and_every_image(browser, page, tmp_path):
    index, _ = page
    _check_page_in_browser(browser, index, tmp_path)


def test_a_tracks_boards_page_in_headless_chromium_links_and_loads_everything(browser, cut_page, board, tmp_path):
    index, _ = cut_page
    links = dict(_check_page_in_browser(browser, index, tmp_path))
    assert {f"#track-{t}" for t in board["tracks"]} <= set(links)  # the contents link every track
    # a click on a header sorts its table
    order = _js(browser, "(function () { var t = document.querySelector('section table.ranked'); "
                         "t.tHead.rows[0].cells[4].click(); "
                         "return Array.from(t.tBodies[0].rows).map(r => parseFloat(r.cells[4].textContent)); })()")
    assert order == sorted(order, reverse=True)


def test_chromium_screenshot_flag_writes_the_page(page, tmp_path):
    index, _ = page
    out = tmp_path / "shot.png"
    subprocess.run([chromium(), *CHROMIUM_FLAGS, f"--user-data-dir={tmp_path / 'profile'}", f"--screenshot={out}",
                    "--window-size=1200,1400", index.as_uri()], check=True, capture_output=True, timeout=120)
    from PIL import Image

    assert Image.open(out).size == (1200, 1400)
