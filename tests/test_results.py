"""Result files and pictures: leaderboard provenance, the opt-in README block, and plots a user can read."""

from __future__ import annotations

import json

import matplotlib
import numpy as np
import pytest

import swarm_env
from swarm_env.evaluation import rank_board as lb
from swarm_env.evaluation import suites


@pytest.fixture
def tiny_quick_suite(suite_episodes):
    suite_episodes("quick", {"paper-n10-v0": 2, "paper-n20-v0": 1, "failures-v0": 2, "polygons-v0": 1})


def test_leaderboard_records_provenance_and_touches_a_readme_only_when_asked(tiny_quick_suite, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    readme = tmp_path / "README.md"
    original = f"# x\n{lb.START}\nOLD TABLE\n{lb.END}\n"
    readme.write_text(original)
    figures = {}
    monkeypatch.setattr(lb, "atomic_savefig", lambda fig, path, **kw: figures.__setitem__(path.name, fig))
    res = suites.run_leaderboard("quick", tmp_path / "lb", policies=["hold", "alg2"], progress=False)
    assert readme.read_text() == original, "no --readme: the README in the working folder must stay as it was"

    prov = json.loads((tmp_path / "lb" / "leaderboard.json").read_text())["provenance"]
    assert prov["suite"] == "quick" and prov["package_version"] == swarm_env.__version__
    assert prov["numpy_version"] == np.__version__ and prov["python_version"]
    by_id = {s["scenario"]["id"]: s for s in prov["scenarios"]}
    assert set(by_id) == {sc.id for sc, _ in suites.suite("quick")}
    assert len(by_id["polygons-v0"]["variants"]) == 5 and len(by_id["polygons-v0"]["seeds"]) == 5
    (n10,) = by_id["paper-n10-v0"]["variants"].values()
    assert n10["n_robots"] == 10 and n10["tick_s"] > 0  # the full config
    seeds = [r["seed"] for r in res["records"] if r["scenario"] == "failures-v0" and r["policy"] == "alg2"]
    assert by_id["failures-v0"]["seeds"] == seeds
    assert prov["policies"]["alg2"]["entry_point"] == "swarm_env.baselines.paper:Alg2Policy"

    # the CDF shows every policy, hold (never at the goal) included
    cdf = figures["time_to_goal_cdf.png"].axes[0]
    labels = cdf.get_legend_handles_labels()[1]
    assert sorted(labels) == ["alg2", "hold (never reached)"]
    hold_line = cdf.get_lines()[labels.index("hold (never reached)")]
    assert len(hold_line.get_xdata()) >= 2 and np.all(hold_line.get_ydata() == 0)
    # no policy line in the max-gap trace shares the theta line's colour
    trace = figures["max_gap_trace.png"].axes[0]
    theta = [ln for ln in trace.get_lines() if ln.get_label().startswith("theta")][0]
    others = [ln for ln in trace.get_lines() if ln.get_label() in ("alg2",)]
    assert others and all(
        matplotlib.colors.to_hex(ln.get_color()) != matplotlib.colors.to_hex(theta.get_color()) for ln in others
    )
    # safe-rate bars carry their values
    bars_ax = figures["safe_rate.png"].axes[0]
    texts = [t.get_text() for t in bars_ax.texts]
    assert len(texts) == 2 and all(t.endswith("%") for t in texts)

    suites.run_leaderboard("quick", tmp_path / "lb", policies=["hold"], progress=False, readme=readme)
    text = readme.read_text()
    assert "OLD TABLE" not in text and "Quick-suite leaderboard" in text


def test_policy_colours_never_take_the_theta_colour():
    cols = lb.policy_colours([f"p{i}" for i in range(15)])
    theta = matplotlib.colors.to_hex(lb.THETA_COLOUR)
    assert all(matplotlib.colors.to_hex(c) != theta for c in cols.values())
    assert len({matplotlib.colors.to_hex(c) for c in list(cols.values())[:9]}) == 9  # distinct for a typical board


def test_safe_rate_axis_zooms_so_that_differences_show():
    lo, hi = lb.safe_rate_ylim([0.97, 0.99, 1.0])
    assert 0.9 < lo < 0.97 and hi > 1.0  # a 0-1 axis would draw these three as equal bars
    lo, hi = lb.safe_rate_ylim([0.2, 0.9])
    assert lo < 0.2
    assert lb.safe_rate_ylim([float("nan")]) == (0.0, 1.12)


# ------------------------------------------------------------------ swarm-env render
def test_render_takes_a_variant_draws_a_title_and_writes_mp4(tmp_path):
    pytest.importorskip("pygame")
    pytest.importorskip("imageio_ffmpeg")
    import imageio_ffmpeg
    from PIL import Image

    from swarm_env.cli import main

    base = ["render", "--policy", "hold", "--scenario", "polygons-v0", "--seconds", "1"]
    assert main([*base, "--variant", "triangle", "--out", str(tmp_path / "t.png")]) == 0
    assert main([*base, "--variant", "square", "--out", str(tmp_path / "s.png")]) == 0
    tri, sq = (np.asarray(Image.open(tmp_path / f)) for f in ("t.png", "s.png"))
    assert tri.shape == sq.shape and tri.shape[0] > tri.shape[1]  # the title band on top of the square frame
    band = tri.shape[0] - tri.shape[1]
    assert (tri[:band] < 100).any(), "no title text in the band"
    assert not np.array_equal(tri[band:], sq[band:]), "--variant was ignored: same body drawn"
    assert main([*base, "--variant", "hexagon", "--out", str(tmp_path / "h.png")]) == 2

    assert main([*base, "--variant", "square", "--out", str(tmp_path / "m.mp4")]) == 0
    reader = imageio_ffmpeg.read_frames(str(tmp_path / "m.mp4"))
    meta = next(reader)
    frames = list(reader)
    assert meta["fps"] == 10 and meta["size"][0] == sq.shape[1]
    assert len(frames) == 11  # 1 s at 10 frames per second, and the first frame


def test_titled_frames_name_policy_scenario_variant_and_seed():
    from swarm_env.cli import titled_frames

    frames = [np.zeros((100, 480, 3), np.uint8)]
    short, long_ = titled_frames(frames, "a")[0], titled_frames(frames, "x" * 300)[0]
    assert short.shape[0] > 100 and short.shape[1] == 480
    assert (short[: short.shape[0] - 100] < 128).sum() < (long_[: long_.shape[0] - 100] < 128).sum()


def test_render_module_creates_the_folder_or_says_why_not(tmp_path, capsys):
    pytest.importorskip("pygame")
    from swarm_env.render import _main

    _main([str(tmp_path / "out" / "dir" / "frame.png"), "--steps", "1"])
    assert (tmp_path / "out" / "dir" / "frame.png").stat().st_size > 0
    (tmp_path / "file").write_text("")
    with pytest.raises(SystemExit) as e:
        _main([str(tmp_path / "file" / "x" / "frame.png"), "--steps", "1"])
    assert e.value.code == 1 and "cannot write" in capsys.readouterr().err
