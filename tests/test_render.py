"""Tests for the pygame renderer: frames, robot states and gap colours, PettingZoo's render test, a missing pygame.

Colours are checked at pixels computed from the renderer's own world-to-pixel map, at robot centres and at the
middle of gap bands, where no other shape is drawn.
"""

from __future__ import annotations

import math
import sys

import numpy as np
import pytest
from gymnasium.error import DependencyNotInstalled

import swarm_env
from swarm_env import render
from swarm_env.core import Core
from swarm_env.render import Renderer

pygame = pytest.importorskip("pygame")

TWO_PI = 2.0 * math.pi
FOUR = [0.3, 1.9, 3.5, 5.0]  # angles of a four-robot test configuration, rad


def make_core(n_robots: int = 4, angles: list[float] | None = FOUR, **cfg) -> Core:
    core = Core(n_robots=n_robots, **cfg)
    core.reset(seed=0, options=None if angles is None else {"angles": angles})
    return core


def refresh(core: Core) -> None:
    """After setting robot states by hand: rebuild the ring links and the metrics."""
    mask = np.ones(core.B, dtype=bool)
    core.relink(mask)
    core.metrics.update(core, mask)


def pixel(frame: np.ndarray, xy_px: np.ndarray) -> tuple[int, int, int]:
    x, y = np.round(xy_px).astype(int)
    return tuple(int(c) for c in frame[y, x])


def count(frame: np.ndarray, xy_px: np.ndarray, rgb: tuple[int, int, int], half: int = 10) -> int:
    """Pixels of colour rgb in the square of side 2 * half + 1 around xy_px."""
    x, y = np.round(xy_px).astype(int)
    patch = frame[y - half : y + half + 1, x - half : x + half + 1]
    return int(np.count_nonzero(np.all(patch == np.array(rgb, dtype=np.uint8), axis=-1)))


def robot_pixel(rend: Renderer, core: Core, i: int, b: int = 0) -> np.ndarray:
    return rend.to_pixels(core.body.robot_position_m(core.angle_rad[b, i]))


def shadow_pixel(rend: Renderer, core: Core, angle: float) -> np.ndarray:
    gc, rad = core.body.gc, core.body.rad_m
    return rend.to_pixels(gc + rad * np.array([math.cos(angle), math.sin(angle)]))


@pytest.fixture
def dummy_video(monkeypatch):
    """A headless SDL video driver for the human window; the display is shut again afterwards."""
    monkeypatch.setenv("SDL_VIDEODRIVER", "dummy")
    yield
    pygame.display.quit()


# ---------------------------------------------------------------------- rgb_array frames
def test_frame_is_height_width_3_uint8():
    core = make_core()
    frame = Renderer(core, "rgb_array", 10).draw(0)
    assert frame.shape == (480, 480, 3) and frame.dtype == np.uint8
    wide = Renderer(core, "rgb_array", 10, width=320, height=200).draw(0)
    assert wide.shape == (200, 320, 3) and wide.dtype == np.uint8


def test_each_draw_returns_a_fresh_array():
    rend = Renderer(make_core(), "rgb_array", 10)
    a = rend.draw(0)
    b = rend.draw(0)
    assert a is not b and not np.shares_memory(a, b)
    np.testing.assert_array_equal(a, b)
    a[:] = 0  # a caller may write into its frame
    np.testing.assert_array_equal(rend.draw(0), b)


def test_drawing_opens_no_display_in_rgb_array_mode():
    pygame.display.quit()
    Renderer(make_core(), "rgb_array", 10).draw(0)
    assert not pygame.display.get_init()


def test_pixels_change_when_robots_move_and_robots_are_drawn_where_they_are():
    core = make_core()
    rend = Renderer(core, "rgb_array", 10)
    before = rend.draw(0)
    old = [robot_pixel(rend, core, i) for i in range(4)]
    for _ in range(40):
        core.step(np.ones((1, 4)))  # every robot counter-clockwise at tau
    after = rend.draw(0)
    assert np.any(before != after)
    for i in range(4):
        assert pixel(after, robot_pixel(rend, core, i)) == render.ROBOT_RGB["live"][0]
        assert pixel(after, old[i]) != render.ROBOT_RGB["live"][0]  # moved off its old spot (about 8 px)


def test_each_batch_env_is_drawn_from_its_own_state():
    core = Core(n_robots=4, batch_size=2)
    core.reset(seed=[1, 2])
    rend = Renderer(core, "rgb_array", 10)
    assert np.any(rend.draw(0) != rend.draw(1))
    with pytest.raises(IndexError, match="environment index"):
        rend.draw(2)


def test_stuck_crashed_and_joined_robots_are_drawn_differently():
    core = make_core(n_robots=4, n_spare=1)
    rend = Renderer(core, "rgb_array", 10)
    frame = rend.draw(0)
    assert pixel(frame, robot_pixel(rend, core, 1)) == render.ROBOT_RGB["live"][0]
    assert pixel(frame, robot_pixel(rend, core, 2)) == render.ROBOT_RGB["live"][0]

    core.live[0, 1] = False  # stuck: present, not live
    core.live[0, 2] = core.present[0, 2] = False  # crashed: gone, drawn where it left
    core.crashed[0, 2] = True
    core.angle_rad[0, 4] = 4.2  # a robot joins in the spare slot
    core.live[0, 4] = core.present[0, 4] = core.joined[0, 4] = True
    refresh(core)
    frame = rend.draw(0)

    assert pixel(frame, robot_pixel(rend, core, 1)) == render.ROBOT_RGB["stuck"][0]
    crashed = render.ROBOT_RGB["crashed"][0]
    assert count(frame, robot_pixel(rend, core, 2), crashed, half=1) > 0  # the x crosses its centre
    joined = robot_pixel(rend, core, 4)
    assert pixel(frame, joined) == render.ROBOT_RGB["live"][0]
    assert count(frame, joined, render.ROBOT_RGB["joined"][0]) >= 20  # a ring around it
    # none around a robot there from the start
    assert count(frame, robot_pixel(rend, core, 0), render.ROBOT_RGB["joined"][0]) == 0
    left, _ = rend.overlay_lines(0)
    assert "alive 3" in left and "stuck 1, crashed 1" in left


@pytest.mark.parametrize(
    ("angles", "theta", "expected"),
    [
        # Two robots: gap 1.0 is within 2*pi/2 + delta (goal), 2*pi - 1 is above theta = pi (unsafe).
        ([0.0, 1.0], math.pi, [render.GAP_RGB["goal"], render.GAP_RGB["unsafe"]]),
        # Three robots, goal bound 2*pi/3 + 0.2 = 2.29: gaps 2.5 and 2.38 are only safe, 1.4 is in the goal.
        ([0.0, 2.5, 3.9], math.pi, [render.GAP_RGB["safe"], render.GAP_RGB["goal"], render.GAP_RGB["safe"]]),
        # The same with theta = 2.4 < 2.5: red wins over amber.
        ([0.0, 2.5, 3.9], 2.4, [render.GAP_RGB["unsafe"], render.GAP_RGB["goal"], render.GAP_RGB["safe"]]),
    ],
)
def test_gap_bands_are_coloured_by_size_against_the_goal_bound_and_theta(angles, theta, expected):
    core = make_core(n_robots=len(angles), angles=angles, theta_rad=theta)
    rend = Renderer(core, "rgb_array", 10)
    frame = rend.draw(0)
    ends = angles[1:] + [angles[0] + TWO_PI]
    for a0, a1, rgb in zip(angles, ends, expected):
        assert pixel(frame, shadow_pixel(rend, core, 0.5 * (a0 + a1))) == rgb


def test_a_lone_robot_and_no_live_robot_draw_without_error():
    core = make_core(n_robots=1, angles=[1.0])
    rend = Renderer(core, "rgb_array", 10)
    assert pixel(rend.draw(0), shadow_pixel(rend, core, 3.0)) == render.GAP_RGB["unsafe"]  # the full turn
    core.live[0, 0] = False
    refresh(core)
    frame = rend.draw(0)
    assert pixel(frame, robot_pixel(rend, core, 0)) == render.ROBOT_RGB["stuck"][0]


@pytest.mark.parametrize("body", ["circle", "square", "triangle", "rectangle", "ngon", "random", "vertices"])
def test_circle_and_polygon_bodies_fit_the_frame(body):
    kw = {"body": ((0.0, 0.0), (3.0, 0.0), (3.0, 1.0), (0.0, 2.0))} if body == "vertices" else {"body": body}
    core = make_core(n_robots=12, angles=None, **kw)
    rend = Renderer(core, "rgb_array", 10)
    frame = rend.draw(0)
    assert frame.shape == (480, 480, 3)
    inside = rend.to_pixels(core.body.gc) + np.array([20.0, 0.0])  # beside the gc cross, inside the body
    assert pixel(frame, inside) == render.BODY_RGB
    for i in range(12):
        x, y = robot_pixel(rend, core, i)
        assert 20 <= x <= 460 and 20 <= y <= 460  # robots keep a margin from the frame's edge
        assert pixel(frame, (x, y)) == render.ROBOT_RGB["live"][0]


def test_overlay_shows_status_and_the_fault_margin_or_a_dash_without_one(monkeypatch):
    core = make_core()
    rend = Renderer(core, "rgb_array", 10)
    left, right = rend.overlay_lines(0)
    assert left[0] == "t = 0.0 s" and "alive 4" in left
    assert f"max gap {core.metrics.max_gap_rad[0]:.2f} rad" in left
    assert right[0] == ("SAFE" if core.metrics.safe[0] else "UNSAFE")
    assert right[1] == ("GOAL" if core.metrics.goal[0] else "not in goal")
    monkeypatch.setattr(core.metrics, "fault_margin", np.array([2]), raising=False)
    assert rend.overlay_lines(0)[1][2] == "fault margin 2"
    with_margin = rend.draw(0)
    monkeypatch.delattr(core.metrics, "fault_margin")  # metrics without the attribute
    assert rend.overlay_lines(0)[1][2] == "fault margin -"
    assert np.any(rend.draw(0) != with_margin)


def test_bad_arguments_say_what_is_allowed():
    core = make_core()
    with pytest.raises(ValueError, match="render mode"):
        Renderer(core, "ansi", 10)
    with pytest.raises(ValueError, match="fps"):
        Renderer(core, "rgb_array", 0)
    with pytest.raises(ValueError, match="frame size"):
        Renderer(core, "rgb_array", 10, width=10, height=480)


# ---------------------------------------------------------------------- human window
def test_human_mode_shows_a_window_and_returns_none(dummy_video):
    core = make_core()
    rend = Renderer(core, "human", 1000)
    assert rend.draw(0) is None
    assert pygame.display.get_surface().get_size() == (480, 480)
    rend.close()
    assert not pygame.display.get_init()
    assert rend.draw(0) is None  # drawing again opens a new window
    rend.close()


def test_a_human_window_still_opens_after_rgb_array_frames(dummy_video):
    core = make_core()
    Renderer(core, "rgb_array", 10).draw(0)
    rend = Renderer(core, "human", 1000)
    assert rend.draw(0) is None and pygame.display.get_surface() is not None
    rend.close()


# ---------------------------------------------------------------------- through the env
def test_env_render_returns_frames_and_closes():
    env = swarm_env.parallel_env(n_robots=6, body="square", render_mode="rgb_array", seed=0)
    env.reset()
    first = env.render()
    env.step({a: np.array([1.0], dtype=np.float32) for a in env.agents})
    assert first.shape == (480, 480, 3) and np.any(env.render() != first)
    env.close()


@pytest.mark.filterwarnings("ignore:The old environment creation API:DeprecationWarning")  # pettingzoo.test's own
def test_pettingzoo_render_test_on_the_aec_env(dummy_video, monkeypatch):
    from pettingzoo.test import render_test
    env_class = type(swarm_env.parallel_env(n_robots=4))
    monkeypatch.setitem(env_class.metadata, "render_fps", 1000)  # the window need not wait 0.1 s a frame
    render_test(lambda render_mode: swarm_env.env(n_robots=4, render_mode=render_mode, seed=0))


def test_a_crowded_ring_draws_its_gaps_and_a_sampled_subset_of_markers():
    core = make_core(n_robots=300, angles=None, robot_radius_m=0.005)
    sampled, every = (Renderer(core, "rgb_array", width=220, height=220, every_marker=e) for e in (False, True))
    stride = sampled.marker_stride(300)
    assert stride > 1 and every.marker_stride(300) == 1
    assert Renderer(make_core(), "rgb_array", width=220, height=220).marker_stride(4) == 1  # a sparse ring: all
    assert f"markers: every {stride}th robot" in sampled.overlay_lines(0)[0]

    def band_pixels(frame: np.ndarray) -> int:
        colours = np.array([render.GAP_RGB["goal"], render.GAP_RGB["safe"], render.GAP_RGB["unsafe"]])
        return int((frame[:, :, None, :] == colours[None, None]).all(-1).any(-1).sum())

    a, b = sampled.draw(0), every.draw(0)
    assert band_pixels(a) > 2 * band_pixels(b)  # every marker covers the gap bands: sampled, they show


@pytest.mark.filterwarnings("ignore:The old environment creation API:DeprecationWarning")
def test_pettingzoo_render_test_without_a_display_names_the_dummy_video_driver(monkeypatch):
    from pettingzoo.test import render_test

    for var in ("DISPLAY", "WAYLAND_DISPLAY", "SDL_VIDEODRIVER"):
        monkeypatch.delenv(var, raising=False)
    monkeypatch.setattr(sys, "platform", "linux")
    with pytest.raises(ValueError, match="SDL_VIDEODRIVER=dummy"):
        render_test(lambda render_mode: swarm_env.env(n_robots=4, render_mode=render_mode, seed=0))


# ---------------------------------------------------------------------- without pygame
def test_missing_pygame_raises_an_error_naming_the_extra(monkeypatch):
    monkeypatch.setitem(sys.modules, "pygame", None)  # makes `import pygame` fail
    with pytest.raises(ImportError, match=r'pip install "swarm_env\[render\]"') as err:
        Renderer(make_core(), "rgb_array", 10)
    assert isinstance(err.value, DependencyNotInstalled)
    env = swarm_env.parallel_env(n_robots=4, render_mode="rgb_array")
    env.reset(seed=0)
    with pytest.raises(DependencyNotInstalled, match=r"swarm_env\[render\]"):
        env.render()
