"""The ``swarm-env`` command (also ``python -m swarm_env``).

=================  ==========================================================================================
``leaderboard``    every registered policy on a suite: LEADERBOARD.md, leaderboard.json, plots, README table
``eval``           one policy (a name or a checkpoint) on one scenario, with overrides; prints the summary
``render``         an animation (GIF) or a frame (PNG) of one episode
``scenarios``      the registered scenarios, one line each
``policies``       the registered policies, one line each
``train``          shared-parameter PPO (``swarm_env.train.ppo``; the ``train`` extra)
``demo``           one short episode, its metrics (the PettingZoo env's infos) printed as it runs
=================  ==========================================================================================

Bad arguments, unknown names, checkpoints that do not fit the env and output paths that cannot be written (checked
before a run starts) exit with code 2 and a one-line reason. A failure during a run (a full disk, a worker process
that died) exits with code 1 and a one-line reason; the previous output files are left as they were.
"""

from __future__ import annotations

import argparse
import io
import math
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

import swarm_env
from swarm_env.config import EnvConfig
from swarm_env.io import atomic_write_bytes, check_writable_file


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # one line, exit code 2
        self.exit(2, f"{self.prog}: error: {message}\n")


def _positive_int(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") from None
    if v < 1:
        raise argparse.ArgumentTypeError(f"expected a number >= 1, got {v}")
    return v


MAX_KWARGS_CHARS = 1 << 16
"""Longest ``--policy-kwargs`` text."""
MAX_KWARGS_DEPTH = 8
"""Deepest nesting of ``--policy-kwargs`` (a policy's parameters are numbers, strings and short lists)."""


def _json_object(text: str) -> dict[str, Any]:
    """``--policy-kwargs``: a JSON object, e.g. ``{"psi_rad": 0.05}``, at most ``MAX_KWARGS_CHARS`` long and
    ``MAX_KWARGS_DEPTH`` deep (checked before it is parsed, so no text can make the parser recurse)."""
    from swarm_env.io import parse_json

    if len(text) > MAX_KWARGS_CHARS:
        raise argparse.ArgumentTypeError(f"expected a JSON object of at most {MAX_KWARGS_CHARS} characters, got "
                                         f"{len(text)}")
    try:
        v = parse_json(text, "the text", max_depth=MAX_KWARGS_DEPTH)
    except ValueError as err:
        shown = text if len(text) <= 60 else text[:57] + "..."
        raise argparse.ArgumentTypeError(f"expected a JSON object such as '{{\"psi_rad\": 0.05}}', got {shown!r} "
                                         f"({err})") from None
    if not isinstance(v, dict):
        shown = text if len(text) <= 60 else text[:57] + "..."
        raise argparse.ArgumentTypeError(f"expected a JSON object of keyword arguments, got {shown!r}")
    return v


def _add_policy_kwargs(p: argparse.ArgumentParser, *, per_policy: bool = False) -> None:
    if per_policy:
        p.add_argument("--policy-kwargs", type=_json_object, metavar="JSON",
                       help='keyword arguments of policies\' factories, by policy name, e.g. '
                            '\'{"alg2": {"psi_rad": 0.05}}\' (checked before the run)')
    else:
        p.add_argument("--policy-kwargs", type=_json_object, metavar="JSON",
                       help='keyword arguments of the policy\'s factory, e.g. \'{"psi_rad": 0.05}\' (checked before '
                            "the run)")


def parse_faults(text: str) -> dict[str, float]:
    """``crash:0.05,join:0.02`` -> {"crash_rate_hz": 0.05, "join_rate_hz": 0.02}; ``none`` -> every rate 0."""
    kinds = ("crash", "stuck", "join", "corrupt")
    if text.strip().lower() == "none":
        return {f"{k}_rate_hz": 0.0 for k in kinds}
    out = {}
    for part in text.split(","):
        kind, sep, rate = part.partition(":")
        kind = kind.strip()
        if not sep or kind not in kinds:
            raise ValueError(f"--faults takes KIND:RATE_HZ pairs like crash:0.05,join:0.02 (kinds: {', '.join(kinds)})")
        if f"{kind}_rate_hz" in out:
            raise ValueError(f"--faults names {kind!r} twice; give each kind once")
        try:
            out[f"{kind}_rate_hz"] = float(rate)
        except ValueError:
            raise ValueError(f"--faults: the rate of {kind!r} must be a number of events per second") from None
    return out


def _seconds(flag: str, value: float | None) -> None:
    """ValueError unless ``value`` (a CLI float) is None or a finite number of seconds > 0."""
    if value is not None and not (math.isfinite(value) and value > 0):
        raise ValueError(f"{flag} must be a finite number of seconds > 0, got {value!r}")


def _overrides(args: argparse.Namespace) -> dict[str, Any]:
    o: dict[str, Any] = {}
    if args.n_robots is not None:
        o["n_robots"] = args.n_robots
    if args.body is not None:
        o["body"] = args.body
    if args.theta is not None:
        o["theta_rad"] = args.theta
    if args.delta is not None:
        o["delta_rad"] = args.delta
    if args.episode_seconds is not None:
        o["episode_s"] = args.episode_seconds
    if args.faults is not None:
        o.update(parse_faults(args.faults))
    return o


def _add_overrides(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("scenario overrides (applied to every variant)")
    g.add_argument("--n-robots", type=_positive_int, help="number of robots")
    g.add_argument("--body", help="body preset: circle, triangle, square, rectangle, ngon, random")
    g.add_argument("--faults", help="Poisson rates, e.g. crash:0.05,join:0.02 (events per second), or none")
    g.add_argument("--theta", type=float, help="safe-state angle theta, radians, in (0, pi]")
    g.add_argument("--delta", type=float, help="goal tolerance delta, radians, >= 0")
    g.add_argument("--episode-seconds", type=float, help="episode length, seconds of simulated time")


def _transport_text(s: dict[str, Any]) -> str:
    if s["transport_success_rate"] is None:
        return ""
    carry, share = s["transport_time_median_s"], s["max_load_share_median"]
    return (
        f", transport success {s['transport_success_rate']:.0%} (median carry "
        f"{'-' if carry is None else f'{carry:.1f} s'}, median largest load share "
        f"{'-' if share is None else f'{share:.2f}'})"
    )


def _warn_impossible(records: list[dict[str, Any]]) -> None:
    """A warning on stderr for records faster than their lower bound (``swarm_env.records.below_lower_bound``)."""
    from swarm_env.records import below_lower_bound

    bad = [r for r in records if r.get("below_lower_bound") or below_lower_bound(r)]
    if not bad:
        return
    shown = ", ".join(f"{r['variant']} episode {r['episode']}: {r['time_to_goal_s']:.2f} s < bound "
                      f"{r['lower_bound_s']:.2f} s" for r in bad[:3])
    print(f"WARNING: {len(bad)} of {len(records)} episodes reached the goal faster than their lower bound allows "
          f"({shown}{', ...' if len(bad) > 3 else ''}). That is physically impossible: the policy changed the "
          "state other than through its actions, or the bound is wrong. These records are flagged "
          "(below_lower_bound) and the leaderboard refuses to rank them.", file=sys.stderr)


def _eval(args: argparse.Namespace) -> int:
    from swarm_env.evaluation.harness import evaluate
    from swarm_env.evaluation.scenarios import get_scenario
    from swarm_env.evaluation.stats import summarize
    from swarm_env.io import atomic_write_json

    scenario = get_scenario(args.scenario)
    from swarm_env.policies import is_checkpoint_name

    name = Path(args.policy).stem if is_checkpoint_name(args.policy) else args.policy
    name = name.replace(":", "__")  # a package.module:Attr policy
    outputs = {"--json file": args.json} if args.json is not None else {}
    if args.out is not None:
        if not args.out.strip():
            raise ValueError("--out: give a folder name, got ''")
        outputs["--out file"] = Path(args.out) / f"{name}__{scenario.id}.json"
    for what, path in outputs.items():  # before the run: a bad path costs a second, not the run
        check_writable_file(path, what)
    records = evaluate(
        args.policy, scenario, episodes=args.episodes, seed=args.seed, workers=args.workers, engine=args.engine,
        overrides=_overrides(args), progress=not args.quiet, policy_kwargs=args.policy_kwargs, variant=args.variant,
    )
    summary = summarize(records)
    _warn_impossible(records)
    for s in summary:
        med = s["time_to_goal_median_s"]
        ratio = s["time_over_bound_median"]
        lo, hi = s["time_to_goal_iqm_ci95_s"]
        print(
            f"{s['policy']} on {s['scenario']}: {s['episodes']} episodes, success {s['success_rate']:.0%}, "
            f"median time to goal {'-' if med is None else f'{med:.1f} s'}, IQM {s['time_to_goal_iqm_s']:.1f} s "
            f"[95% CI {lo:.1f}, {hi:.1f}], time/bound {'-' if ratio is None else f'{ratio:.2f}'}, "
            f"safe rate {s['safe_rate_mean']:.1%}, failures {s['failures']}" + _transport_text(s)
        )
    from swarm_env.evaluation.harness import policy_config
    from swarm_env.provenance import provenance, scenario_provenance

    block = scenario_provenance(scenario, records, **_overrides(args))
    # each variant's config as the policy ran it (a policy's env overrides, e.g. a privileged view, applied)
    block["variants"] = {label: policy_config(args.policy, cfg).to_dict()
                         for label, cfg in scenario.configs(**_overrides(args))
                         if args.variant is None or label == args.variant}
    prov = provenance(**block, policy=args.policy, base_seed=args.seed if args.seed is not None else scenario.seed,
                      policy_kwargs=args.policy_kwargs or {})
    result = {"provenance": prov, "records": records, "summary": summary}
    for path in outputs.values():
        atomic_write_json(path, result)
    return 0


def _leaderboard(args: argparse.Namespace) -> int:
    from swarm_env.evaluation.suites import get_suite, run_leaderboard

    policies = None
    if args.policies is not None:
        policies = [p.strip() for p in args.policies.split(",")]
        if not all(policies):
            raise ValueError(f"--policies takes a comma-separated list of policy names, got {args.policies!r}")
    suite = get_suite(args.suite)
    out = suite.out if args.out is None else args.out
    if args.html is not None:  # before the run: a bad page folder costs a second, not the run
        from swarm_env.evaluation.html import is_page_file
        from swarm_env.io import check_replaceable_folder

        check_replaceable_folder(args.html, is_page_file, "--html folder")
    result = run_leaderboard(
        args.suite, out, workers=args.workers, engine=args.engine, policies=policies,
        readme=args.readme, progress=not args.quiet, episodes=args.episodes, policy_kwargs=args.policy_kwargs,
    )
    print(f"Leaderboard ({args.suite} suite; {len(result['records'])} episodes; written to {out}/LEADERBOARD.md)")
    print(suite.board.text(result))
    for p, why in result["skipped"].items():
        print(f"skipped {p}: {why}")
    if args.html is not None:
        from swarm_env.evaluation.html import write_html

        page = write_html(result, args.html)
        print(f"web page: {page.resolve()}")
    return 0


def _render(args: argparse.Namespace) -> int:
    from swarm_env.core import make_core
    from swarm_env.evaluation.harness import episode_plan, episode_seed, policy_config, resolve_policy
    from swarm_env.evaluation.scenarios import get_scenario
    from swarm_env.render import Renderer
    from swarm_env.rollout import rollout

    out = Path(args.out)
    if out.suffix.lower() not in (".gif", ".png", ".mp4"):
        raise ValueError(
            f"--out must end in .gif or .mp4 (an animation) or .png (one frame), got {args.out!r}"
        )
    check_writable_file(out, "--out file")
    _seconds("--seconds", args.seconds)
    scenario = get_scenario(args.scenario)
    variants = scenario.configs(**_overrides(args))
    labels = [label for label, _ in variants]
    if args.variant is None:
        variant, cfg = variants[0]
    elif args.variant in labels:
        variant, cfg = variants[labels.index(args.variant)]
    else:
        raise ValueError(f"--variant: {scenario.id} has no variant {args.variant!r}; its variants: {', '.join(labels)}")
    cfg = policy_config(args.policy, cfg)
    policy = resolve_policy(args.policy, cfg, **(args.policy_kwargs or {}))
    base_seed = scenario.seed if args.seed is None else args.seed
    seed = episode_seed(base_seed, 0)
    title = f"{args.policy} | {scenario.id} | variant {variant} | seed {base_seed}"
    every = max(1, round(1.0 / (args.fps * cfg.tick_s)))
    ticks = math.inf if args.seconds is None else round(args.seconds / cfg.tick_s)
    still = out.suffix.lower() == ".png"  # one frame: only the last is kept
    shown = min(ticks, cfg.max_ticks) // every + 1
    if not still and shown > MAX_FRAMES:
        raise ValueError(
            f"{shown} frames ({min(ticks, cfg.max_ticks)} ticks at {args.fps} frames per simulated second) would be "
            "kept for the "
            f"animation, more than {MAX_FRAMES}; lower --fps or --seconds, or write a .png of the last frame"
        )
    frames: list[np.ndarray] = []
    state: dict[str, Any] = {}

    def grab(core: Any) -> None:
        if "renderer" not in state:
            state["renderer"] = Renderer(core, mode="rgb_array", fps=args.fps)
        state["core"] = core
        if still:  # one frame, of the last state: drawn once the rollout ends
            return
        if core.tick[0] % every == 0 and core.tick[0] <= ticks:
            if len(frames) >= MAX_FRAMES:  # a plan of several phases may run past the episode length
                raise ValueError(f"the animation would keep more than {MAX_FRAMES} frames; lower --fps or --seconds")
            frames.append(state["renderer"].draw(0))
            state["time_s"] = float(core.time_s[0])

    core = make_core(cfg, batch_size=1)
    core.reset(seed=[seed])
    grab(core)
    # The scenario's whole episode (for transport: form, grip and carry), up to --seconds.
    rollout(core, policy, episode_plan(scenario.transport).phases(), on_tick=grab, stop=lambda c: c.tick[0] >= ticks)
    renderer = state["renderer"]
    if still:
        last = state["core"]
        if last is not core:  # a plan that moved to another core (transport): draw that one
            renderer.close()
            renderer = Renderer(last, mode="rgb_array", fps=args.fps)
        frames = [renderer.draw(0)]
        state["time_s"] = float(last.time_s[0])
    renderer.close()
    from PIL import Image

    frames = titled_frames(frames, title)
    buf = io.BytesIO()
    if out.suffix.lower() == ".png":
        Image.fromarray(frames[-1]).save(buf, format="PNG")
    elif out.suffix.lower() == ".mp4":
        buf.write(mp4_bytes(frames, args.fps))
    else:
        images = [Image.fromarray(f) for f in frames]
        images[0].save(buf, format="GIF", save_all=True, append_images=images[1:], duration=1000 / args.fps, loop=0)
    atomic_write_bytes(out, buf.getvalue())
    shown = 1 if out.suffix.lower() == ".png" else len(frames)
    print(f"wrote {out} ({shown} frame(s), up to {state['time_s']:.1f} s simulated)")
    return 0


MAX_FRAMES = 2000
"""Most frames ``render`` keeps for an animation (a frame is about 1 MB in memory)."""


def titled_frames(frames: list[np.ndarray], title: str) -> list[np.ndarray]:
    """The frames with a title band on top (one line, centred; shrunk to fit the width)."""
    from PIL import Image, ImageDraw, ImageFont

    h, w = frames[0].shape[:2]
    size = max(10, round(w / 34))
    font = ImageFont.load_default(size=size)
    while size > 8 and font.getlength(title) > w - 12:
        size -= 1
        font = ImageFont.load_default(size=size)
    band_h = size + 12
    band = Image.new("RGB", (w, band_h), (255, 255, 255))
    draw = ImageDraw.Draw(band)
    draw.text(((w - font.getlength(title)) / 2, 6), title, fill=(20, 20, 20), font=font)
    draw.line([(0, band_h - 1), (w, band_h - 1)], fill=(200, 200, 200))
    top = np.asarray(band, dtype=np.uint8)
    return [np.concatenate([top, f], axis=0) for f in frames]


def mp4_bytes(frames: list[np.ndarray], fps: int) -> bytes:
    """An H.264 mp4 of the frames, encoded by the ffmpeg that the imageio-ffmpeg package bundles."""
    try:
        import imageio_ffmpeg
    except ImportError:
        raise ValueError(
            "writing .mp4 needs the imageio-ffmpeg package (it bundles ffmpeg): pip install 'swarm_env[render]'"
        ) from None
    import os
    import tempfile

    h, w = frames[0].shape[:2]
    with tempfile.TemporaryDirectory() as tmp:
        path = os.path.join(tmp, "out.mp4")
        # libx264 with yuv420p needs even sizes; macro_block_size=1 keeps ours and pads nothing
        even = [f[: h - h % 2, : w - w % 2] for f in frames]
        writer = imageio_ffmpeg.write_frames(
            path, (even[0].shape[1], even[0].shape[0]), fps=fps, codec="libx264", pix_fmt_out="yuv420p",
            macro_block_size=1, quality=7,
        )
        writer.send(None)  # start ffmpeg
        for f in even:
            writer.send(np.ascontiguousarray(f))
        writer.close()
        with open(path, "rb") as fh:
            return fh.read()


def _scenarios(args: argparse.Namespace) -> int:
    from swarm_env.evaluation.scenarios import VERSIONS, track_scenarios

    for version in VERSIONS.values():
        suites = ", ".join(s.name for s in version.suites)
        print(f"{version.name}: {version.summary} (suites: {suites})")
        for s in version.scenarios:
            print("  " + s.summary_line())
        if version.tracks:
            print(f"  tracks (suite {version.name} ranks on the test split; train on the train split):")
        for track, t in version.tracks.items():
            print(f"  {track}: {t.about}")
            for split in ("train", "test"):
                for s in track_scenarios(version.number, split, track):
                    seeds = s.seeds()
                    labels = ", ".join(label for label, _ in s.variants)
                    print(f"    {split:<5} {s.id:<30} {len(s.variants)} x {s.episodes} episodes, base seed {s.seed} "
                          f"({len(seeds)} seeds), variants: {labels}")
    return 0


def _policies(args: argparse.Namespace) -> int:
    specs = list(swarm_env.registered_policies())
    width = max((len(spec.name) for spec in specs), default=0)
    for spec in specs:
        print(f"{spec.name:<{width}} {spec.summary}")
    return 0


def _train(args: argparse.Namespace) -> int:
    try:
        from swarm_env.train.ppo import main as train_main
    except ImportError as err:
        raise ValueError(f'training needs the optional extra: pip install "swarm_env[train]" ({err})') from None
    return int(train_main(args.train_args, prog="swarm-env train") or 0)


def _demo(args: argparse.Namespace) -> int:
    from swarm_env.core import make_core
    from swarm_env.evaluation.harness import policy_config
    from swarm_env.rollout import rollout
    from swarm_env.structure_forming import episode_metrics

    _seconds("--print-every", args.print_every)
    cfg = EnvConfig(n_robots=args.n_robots, body=args.body, episode_s=args.episode_seconds)
    cfg = policy_config(args.policy, cfg)
    policy = swarm_env.make_policy(args.policy, cfg, **(args.policy_kwargs or {}))
    core = make_core(cfg, batch_size=1)
    core.reset(seed=[args.seed])
    print(
        f"swarm_env demo: {args.policy} on {cfg.n_robots} robots around a {core.body.name} "
        f"(rad {core.body.rad_m:g} m, tau {cfg.tau_radps:.3g} rad/s, theta {cfg.theta_rad:.3g} rad, "
        f"delta {cfg.delta_rad:.3g} rad), seed {args.seed}"
    )
    print(f"{'time_s':>7} {'max_gap_rad':>11} {'min_gap_rad':>11} {'gap_var':>8} {'safe':>5} {'goal':>5} {'margin':>6}")
    every = max(1, round(args.print_every / cfg.tick_s))

    def show(core: Any) -> None:
        # the metrics the PettingZoo env's infos carry (swarm_env.structure_forming.episode_metrics)
        if core.tick[0] % every == 0 or core.tick[0] == cfg.max_ticks or not core.live[0].any():
            info = episode_metrics(core, 0)
            print(
                f"{info['time_s']:7.1f} {info['max_gap_rad']:11.4f} {info['min_gap_rad']:11.4f} "
                f"{info['gap_var']:8.4f} {info['safe']!s:>5} {info['goal']!s:>5} {info['fault_margin']:6d}"
            )

    rollout(core, policy, on_tick=show, stop=lambda c: not c.live[0].any())
    info = episode_metrics(core, 0)
    ttg = info["time_to_goal_s"]  # NOT_YET (-1.0) until the goal is reached
    print(
        f"goal state G(delta) reached {'never' if ttg < 0 else f'at {ttg:.1f} s'}; "
        f"lower bound {info['lower_bound_s']:.1f} s; ideal gap 2*pi/n = {2 * math.pi / cfg.n_robots:.4f} rad"
    )
    return 0


def build_parser() -> argparse.ArgumentParser:
    p = _Parser(prog="swarm-env", description="The swarm_env benchmark: structure forming around a convex body.")
    sub = p.add_subparsers(dest="command", required=True, parser_class=_Parser)

    lb = sub.add_parser("leaderboard", help="every registered policy on a suite; writes and prints the leaderboard")
    from swarm_env.evaluation.suites import SUITES

    lb.add_argument(
        "--suite", choices=list(SUITES), default="quick",
        help="; ".join(f"{s.name}: {s.description}" for s in SUITES.values()) + " (default quick)",
    )
    lb.add_argument(
        "--out", help="folder for LEADERBOARD.md, leaderboard.json, plots (default: the suite's, "
        + ", ".join(f"{s.out} for {s.name}" for s in SUITES.values()) + ")",
    )
    lb.add_argument("--workers", type=_positive_int, default=1, help="worker processes (local engine)")
    lb.add_argument("--engine", choices=["local", "ray"], default="local", help="local processes or a Ray cluster")
    lb.add_argument("--policies", help="comma-separated subset of the registered policies")
    lb.add_argument(
        "--readme", metavar="PATH", help="also replace the leaderboard block of this README (default: touch none)"
    )
    lb.add_argument("--episodes", type=_positive_int, help="episodes per variant (a smoke run; default: the suite's)")
    lb.add_argument("--quiet", action="store_true", help="no progress bar")
    _add_policy_kwargs(lb, per_policy=True)
    lb.add_argument("--html", metavar="DIR", help="also write the board as a static web page into DIR (index.html, "
                    "plots, animations; viewed with no network)")
    lb.set_defaults(func=_leaderboard)

    ev = sub.add_parser("eval", help="one policy on one scenario")
    ev.add_argument(
        "--policy", required=True,
        help="a registered policy name (see `swarm-env policies`), package.module:Attr, or a checkpoint file",
    )
    ev.add_argument("--scenario", required=True, help="a scenario id or name (see `swarm-env scenarios`)")
    ev.add_argument("--episodes", type=_positive_int, help="episodes per variant (default: the scenario's)")
    ev.add_argument("--seed", type=int, help="base seed (default: the scenario's)")
    ev.add_argument("--workers", type=_positive_int, default=1, help="worker processes (local engine)")
    ev.add_argument("--engine", choices=["local", "ray"], default="local", help="local processes or a Ray cluster")
    ev.add_argument("--out", help="folder to write POLICY__SCENARIO.json into")
    ev.add_argument("--json", help="file to write {records, summary} into")
    ev.add_argument("--quiet", action="store_true", help="no progress bar")
    ev.add_argument("--variant", help="only this variant of the scenario (default: all; see `swarm-env scenarios`)")
    _add_policy_kwargs(ev)
    _add_overrides(ev)
    ev.set_defaults(func=_eval)

    rd = sub.add_parser("render", help="an animation (.gif, .mp4) or a frame (.png) of one episode")
    rd.add_argument(
        "--policy", required=True, help="a registered policy name, package.module:Attr, or a checkpoint file"
    )
    rd.add_argument("--scenario", required=True, help="a scenario id or name")
    rd.add_argument("--variant", help="which variant of the scenario (default: its first; see `swarm-env scenarios`)")
    rd.add_argument("--out", required=True, help="FILE.gif or FILE.mp4 (an animation) or FILE.png (the last frame)")
    rd.add_argument("--seed", type=int, help="base seed (default: the scenario's)")
    rd.add_argument("--fps", type=_positive_int, default=10, help="frames per second of simulated time")
    rd.add_argument("--seconds", type=float, help="simulated seconds to show (default: the whole episode)")
    _add_policy_kwargs(rd)
    _add_overrides(rd)
    rd.set_defaults(func=_render)

    sub.add_parser("scenarios", help="list the registered scenarios").set_defaults(func=_scenarios)
    sub.add_parser("policies", help="list the registered policies").set_defaults(func=_policies)

    tr = sub.add_parser("train", help="shared-parameter PPO (arguments go to train.ppo; see `swarm-env train -h`)",
                        add_help=False)
    tr.add_argument("train_args", nargs=argparse.REMAINDER)
    tr.set_defaults(func=_train)


    d = sub.add_parser("demo", help="one short episode, its metrics printed as it runs")
    d.add_argument("--policy", default="alg2", help="a registered policy name (see `swarm-env policies`)")
    d.add_argument("--n-robots", type=_positive_int, default=10, help="number of robots")
    d.add_argument("--body", default="circle", help="body preset: circle, triangle, square, rectangle, ngon, random")
    d.add_argument("--episode-seconds", type=float, default=30.0, help="episode length, seconds of simulated time")
    d.add_argument("--seed", type=int, default=0, help="seed of the episode")
    d.add_argument("--print-every", type=float, default=5.0, help="print a row every this many simulated seconds")
    _add_policy_kwargs(d)
    d.set_defaults(func=_demo)
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command ``argv`` (default: the process's arguments); returns the exit code (0, 1, 2 or 130).

    Everything, from building the parser on, runs inside the one error handler: Ctrl-C at any moment is one line
    and code 130, a bad value one line and code 2, a failure during the run one line and code 1."""
    import signal

    from swarm_env import _interrupt

    quiet = signal.getsignal(signal.SIGINT) is _interrupt._quit  # the command's own process (swarm_env/__init__)
    try:
        if quiet:
            _interrupt.restore_python_interrupt()
        return _run(argv)
    except KeyboardInterrupt:
        return _fail(130, "interrupted; the previous output files were left as they were")
    finally:
        if quiet:  # Ctrl-C while the interpreter shuts down (it joins threads) stays one line too
            _interrupt.install_quiet_interrupt()


def _run(argv: Sequence[str] | None) -> int:
    from concurrent.futures import BrokenExecutor

    try:
        argv = list(sys.argv[1:] if argv is None else argv)
        parser = build_parser()
        if argv and argv[0] == "train":
            # Everything after it goes to the training script (argparse's REMAINDER drops leading --options).
            args = argparse.Namespace(func=_train, train_args=argv[1:])
        else:
            args = parser.parse_args(argv)
        return args.func(args)
    except KeyboardInterrupt:
        return _fail(130, "interrupted; the previous output files were left as they were")
    except (ValueError, TypeError, OverflowError) as err:
        return _fail(2, str(err))
    except (MemoryError, RecursionError) as err:
        return _fail(1, f"{type(err).__name__}: the run needs more than this machine has; nothing was written")
    except OSError as err:  # a full disk, a folder that became read-only, ... during the run
        where = f" ({err.filename})" if err.filename else ""
        return _fail(1, f"{err.strerror or err}{where}; the previous output files were left as they were")
    except BrokenExecutor:
        return _fail(1, "a worker process died (killed, or out of memory); nothing was written")


def _fail(code: int, message: str) -> int:
    """Print a one-line error and return the exit code."""
    lines = message.strip().splitlines() or ["unknown error"]
    print(f"swarm-env: error: {lines[0]}", file=sys.stderr)
    return code


if __name__ == "__main__":
    sys.exit(main())
