"""Drawing one environment of a batched core: the body, its shadow circle, the robots and the gaps between them.

``Renderer(core, mode, fps)`` draws environment ``b`` of a ``swarm_env.core.Core`` with pygame (the optional extra:
``pip install "swarm_env[render]"``), imported only when a Renderer is made:

- ``"rgb_array"``: ``draw(b)`` returns a fresh (H, W, 3) uint8 frame, drawn on an off-screen Surface. No display is
  opened and no global setting is changed, so a later ``"human"`` window still works.
- ``"human"``: ``draw(b)`` shows the frame in a pygame window, waits to keep ``fps`` frames per second, returns None.

What a frame shows (world axes: +x right, +y up, so counter-clockwise on screen is counter-clockwise around gc):

- the body (polygon or disc), its enclosing shadow circle C = (gc, rad) dashed, and gc as a cross;
- each robot at its real position (radius ``robot_radius_m``, at least a few pixels): live robots blue discs,
  stuck robots (present, not live) purple squares, crashed robots a grey x where they left, robots that joined
  during the episode with a teal ring; a thin ray joins each live robot to its shadow on C. Everything about where
  robots and body are comes from the core's backend pose hooks (``swarm_env.core.Backend``): ``robot_positions_m(b)``
  (on the path for the kinematic backend, where the bodies really are for pymunk), ``robot_headings_rad(b)`` (a
  heading tick on each live robot, when robots have headings), ``grip_mask(b)`` (a dark ring on each robot that holds
  the lifted body) and ``body_pose_m(b)`` (the body drawn where it has been carried; the resting body stays in the
  background);
- the gap from each live robot to the next live one as a band on C: green up to 2*pi/n + delta (the goal bound),
  amber up to theta (still safe), red above theta (unsafe);
- text: simulated time, robots alive (and stuck / crashed when there are any), the largest gap, safe / goal, and
  the fault margin when the metrics carry one (``-`` otherwise); a legend in the bottom corners.

On a crowded ring (robots closer on C than a marker's width, e.g. a few hundred robots in a small frame) every
marker would merge into one solid band: the frame then draws every gap band but the markers, rays and ticks of a
sampled subset of the live robots only (every k-th around the ring, ``marker_stride``; every stuck, crashed and
joined robot still), and says so in its text ("markers: every k-th robot"). ``every_marker=True`` draws them all.

The body, circle and legend are drawn once into a background; a frame costs one blit plus O(N) shapes.
``python -m swarm_env.render docs/frame.png`` writes the example frame of the docs.
"""

from __future__ import annotations

import math
import os
from typing import TYPE_CHECKING, Any

import numpy as np
from gymnasium.error import DependencyNotInstalled
from numpy.typing import NDArray

from swarm_env.checks import is_real
from swarm_env.goal import goal_bound_rad, safe_bound_rad
from swarm_env.ring import TWO_PI

if TYPE_CHECKING:
    from swarm_env.core import Core

MODES = ("rgb_array", "human")
INSTALL_HINT = 'pygame is not installed; rendering needs the optional extra: pip install "swarm_env[render]"'

# Colours (R, G, B).
BACKGROUND_RGB = (250, 250, 247)
BODY_RGB = (214, 220, 229)
BODY_EDGE_RGB = (88, 98, 112)
SHADOW_RGB = (140, 140, 140)
RAY_RGB = (190, 196, 204)
GC_RGB = (40, 40, 40)
TEXT_RGB = (30, 30, 30)
GRIP_RGB = (20, 20, 20)  # ring around a robot that holds the lifted body
CARRIED_RGB = (180, 190, 205)  # the body where it has been carried to

ROBOT_RGB: dict[str, tuple[tuple[int, int, int], tuple[int, int, int] | None]] = {
    "live": ((31, 119, 180), (16, 62, 94)),  # a disc: fill, edge
    "stuck": ((148, 103, 189), (70, 40, 100)),  # a square: fill, edge
    "crashed": ((128, 128, 128), None),  # a cross where it left
    "joined": ((23, 170, 190), None),  # a ring around a live robot's disc
}
"""The marker colours of each kind of robot, in the legend's order (``Renderer._marker`` draws them)."""
GAP_RGB = {"goal": (44, 160, 44), "safe": (245, 160, 0), "unsafe": (214, 39, 40)}
"""The band colour of a gap: in the goal (<= 2*pi/n + delta), safe (<= theta), unsafe (> theta)."""

MIN_ROBOT_PX = 4  # a robot is never drawn smaller than this radius, pixels
GAP_BAND_PX = 5  # width of the gap bands on the shadow circle, pixels
ARC_STEP_RAD = 0.04  # angular resolution of the bands and of the disc body


class RenderDependencyError(DependencyNotInstalled, ImportError):
    """pygame is missing: caught by ``except ImportError`` and by Gymnasium's ``DependencyNotInstalled``."""


def _import_pygame() -> Any:
    # The banner pygame prints on import is noise in logs and test output; setdefault leaves a user's choice alone.
    os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")
    try:
        import pygame
        import pygame.surfarray  # noqa: F401  (needs numpy; loaded here so a broken install fails early)
    except ImportError as err:
        raise RenderDependencyError(INSTALL_HINT) from err
    return pygame


def _fmt_margin(value: Any) -> str:
    v = float(value)
    if not math.isfinite(v):
        return "-"
    return str(int(v)) if v == int(v) else f"{v:.2f}"


def check_display() -> None:
    """Raise ValueError when a ``"human"`` window could not be shown: on Linux with neither ``DISPLAY`` nor
    ``WAYLAND_DISPLAY`` set (pygame would open no window and draw nowhere), unless ``SDL_VIDEODRIVER`` names a
    headless driver on purpose (``dummy``, ``offscreen``)."""
    import sys

    if sys.platform.startswith("linux") and not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
        if os.environ.get("SDL_VIDEODRIVER") in ("dummy", "offscreen"):
            return  # an explicit headless SDL driver: the caller knows the window is not shown
        raise ValueError(
            'render_mode="human" needs a display (DISPLAY or WAYLAND_DISPLAY is not set): use render_mode="rgb_array" '
            "and save the frames (swarm-env render writes GIF and mp4), run under a display (e.g. xvfb-run), or set "
            "SDL_VIDEODRIVER=dummy to draw the window nowhere (what a headless test such as PettingZoo's "
            "render_test needs: SDL_VIDEODRIVER=dummy python -m pytest ...)"
        )


class Renderer:
    """Draws environment ``b`` of a core, to an array or to a window.

    Parameters
    ----------
    core : Core
        The batched core; read at every ``draw``, never modified.
    mode : {"rgb_array", "human"}
    fps : float
        Frames per second of the human window (``draw`` waits to keep it); unused for ``"rgb_array"``.
    width, height : int
        Frame size in pixels (default 480 x 480).
    every_marker : bool
        Draw every robot's marker even on a crowded ring (default: a sampled subset there, the module docstring).
    """

    def __init__(self, core: Core, mode: str = "rgb_array", fps: float = 10, *, width: int = 480, height: int = 480,
                 every_marker: bool = False):
        if mode not in MODES:
            raise ValueError(f"render mode must be one of {MODES}, got {mode!r}")
        whole = isinstance(width, (int, np.integer)) and isinstance(height, (int, np.integer))
        if not whole or min(width, height) < 64:
            raise ValueError(f"frame size must be whole pixels, at least 64 x 64, got {width!r} x {height!r}")
        if not (is_real(fps) and fps > 0):
            raise ValueError(f"fps must be a number > 0, got {fps!r}")
        if mode == "human":
            check_display()
        pg = _import_pygame()
        self._pg = pg
        self.core = core
        self.mode = mode
        self.fps = fps
        self.size = (int(width), int(height))
        cfg = core.config
        body = core.body
        self._body = body
        self._gc = np.asarray(body.gc, dtype=np.float64)
        # Scale so that the farthest thing drawn (the shadow circle or a robot on a mitred corner of the path, plus
        # its radius) fits with a margin; the corners of the frame are left for the text.
        if body.is_circle:
            reach = body.rad_m + body.standoff_m
        else:
            corners = body.robot_position_m(body.path_vertex_angle) - self._gc
            reach = max(body.rad_m, float(np.hypot(corners[:, 0], corners[:, 1]).max()))
        reach += cfg.robot_radius_m
        side = min(self.size)
        margin = max(16.0, 0.07 * side)
        self._scale = (side / 2.0 - margin) / reach  # pixels per metre
        self._centre = np.array([self.size[0] / 2.0, self.size[1] / 2.0])
        self._robot_px = max(MIN_ROBOT_PX, round(cfg.robot_radius_m * self._scale))
        self._shadow_px = body.rad_m * self._scale
        self.every_marker = bool(every_marker)
        pg.font.init()  # fonts only: initialises no display
        self._line_px = max(11, round(side / 32))
        self._font = pg.font.Font(None, max(12, round(side / 26)))
        self._font_bold = pg.font.Font(None, max(12, round(side / 26)))
        self._font_bold.set_bold(True)
        self._background = self._draw_background()
        self._surface = self._new_surface()
        self._window: Any = None
        self._clock: Any = None

    # ------------------------------------------------------------------ public
    def marker_stride(self, n_live: int) -> int:
        """1 when ``n_live`` robots' markers fit apart on the shadow circle, else the k such that every k-th live
        robot's marker is drawn (markers then at least a marker's width plus 2 pixels apart)."""
        if self.every_marker or n_live <= 1:
            return 1
        spacing = TWO_PI * self._shadow_px / n_live  # pixels between neighbours on C at even spacing
        return max(1, math.ceil((2 * self._robot_px + 2) / spacing))

    def to_pixels(self, xy_m: NDArray[np.float64]) -> NDArray[np.float64]:
        """Pixel coordinates (..., 2) (x right, y down) of world points (..., 2) in metres."""
        d = (np.asarray(xy_m, dtype=np.float64) - self._gc) * self._scale
        return np.stack([self._centre[0] + d[..., 0], self._centre[1] - d[..., 1]], axis=-1)

    def overlay_lines(self, b: int) -> tuple[list[str], list[str]]:
        """The text of environment b's frame: (top-left lines, top-right lines)."""
        self._check_env(b)
        core = self.core
        m = core.metrics
        stuck = int(np.count_nonzero(core.present[b] & ~core.live[b]))
        crashed = int(np.count_nonzero(core.crashed[b]))
        left = [f"t = {float(core.time_s[b]):.1f} s", f"alive {int(m.n_alive[b])}"]
        extra = [f"{k} {v}" for k, v in (("stuck", stuck), ("crashed", crashed)) if v]
        if extra:
            left.append(", ".join(extra))
        left.append(f"max gap {float(m.max_gap_rad[b]):.2f} rad")
        stride = self.marker_stride(int(np.count_nonzero(core.live[b])))
        if stride > 1:
            left.append(f"markers: every {stride}th robot")
        margin = getattr(m, "fault_margin", None)
        right = [
            "SAFE" if m.safe[b] else "UNSAFE",
            "GOAL" if m.goal[b] else "not in goal",
            f"fault margin {'-' if margin is None else _fmt_margin(np.asarray(margin)[b])}",
        ]
        return left, right

    def draw(self, b: int = 0) -> NDArray[np.uint8] | None:
        """Draw environment b: a fresh (H, W, 3) uint8 array in ``"rgb_array"`` mode, None in ``"human"`` mode."""
        self._check_env(b)
        pg = self._pg
        surf = self._surface
        surf.blit(self._background, (0, 0))
        self._draw_carried_body(surf, b)
        self._draw_gaps(surf, b)
        self._draw_robots(surf, b)
        self._draw_text(surf, b)
        if self.mode == "rgb_array":
            view = pg.surfarray.pixels3d(surf)  # (W, H, 3), locks the surface until released
            frame = np.transpose(view, (1, 0, 2)).copy()
            del view
            return frame
        self._show(surf)
        return None

    def close(self) -> None:
        """Close the window (human mode); the renderer can draw again afterwards (a new window opens)."""
        if self._window is not None:
            self._pg.display.quit()
            self._window = None
            self._clock = None

    # ------------------------------------------------------------------ drawing
    def _check_env(self, b: int) -> None:
        if not (isinstance(b, (int, np.integer)) and 0 <= b < self.core.B):
            raise IndexError(f"environment index must be an integer in [0, {self.core.B}), got {b!r}")

    def _circle_points(self, radius_px: float, a0: float, a1: float) -> NDArray[np.float64]:
        k = max(2, math.ceil((a1 - a0) / ARC_STEP_RAD) + 1)
        t = np.linspace(a0, a1, k)
        c = self.to_pixels(self._gc)
        return np.stack([c[0] + radius_px * np.cos(t), c[1] - radius_px * np.sin(t)], axis=1)

    def _new_surface(self) -> Any:
        # 24-bit with bytes in R, G, B order: the (W, H, 3) pixel view transposes to a C-ordered (H, W, 3) array,
        # so a frame costs one memcpy.
        return self._pg.Surface(self.size, 0, 24, (0xFF, 0xFF00, 0xFF0000, 0))

    def _draw_background(self) -> Any:
        pg = self._pg
        surf = self._new_surface()
        surf.fill(BACKGROUND_RGB)
        body = self._body
        gc_px = self.to_pixels(self._gc)
        if body.is_circle:
            outline = self._circle_points(self._shadow_px, 0.0, TWO_PI)[:-1]
        else:
            outline = self.to_pixels(body.vertices)
        pg.draw.polygon(surf, BODY_RGB, outline.tolist())
        pg.draw.lines(surf, BODY_EDGE_RGB, True, outline.tolist(), 2)
        # The shadow circle, dashed: 72 dashes with gaps of equal length.
        dash = np.linspace(0.0, TWO_PI, 145)
        c = gc_px
        for a0, a1 in zip(dash[0:-1:2], dash[1::2]):
            p0 = (c[0] + self._shadow_px * math.cos(a0), c[1] - self._shadow_px * math.sin(a0))
            p1 = (c[0] + self._shadow_px * math.cos(a1), c[1] - self._shadow_px * math.sin(a1))
            pg.draw.line(surf, SHADOW_RGB, p0, p1, 1)
        arm = max(4, round(min(self.size) / 80))
        x, y = round(c[0]), round(c[1])
        pg.draw.line(surf, GC_RGB, (x - arm, y), (x + arm, y), 2)
        pg.draw.line(surf, GC_RGB, (x, y - arm), (x, y + arm), 2)
        self._draw_legend(surf)
        return surf

    def _draw_legend(self, surf: Any) -> None:
        pg = self._pg
        w, h = self.size
        pad = 6
        lh = self._line_px + 3
        r = max(3, round(lh / 3))
        y0 = h - pad - lh * len(ROBOT_RGB)
        for k, label in enumerate(ROBOT_RGB):
            cx, cy = pad + r + 2, y0 + k * lh + lh // 2
            self._marker(surf, cx, cy, r, label)
            text = self._font.render(label, True, TEXT_RGB)
            surf.blit(text, (cx + r + 8, cy - text.get_height() // 2))
        theta = self.core.config.theta_rad
        gaps = [
            ("gap <= 2pi/n + delta", GAP_RGB["goal"]),
            (f"gap <= theta ({theta:.2f} rad)", GAP_RGB["safe"]),
            ("gap > theta", GAP_RGB["unsafe"]),
        ]
        y0 = h - pad - lh * len(gaps)
        for k, (label, rgb) in enumerate(gaps):
            text = self._font.render(label, True, TEXT_RGB)
            cy = y0 + k * lh + lh // 2
            tx = w - pad - text.get_width()
            surf.blit(text, (tx, cy - text.get_height() // 2))
            pg.draw.rect(surf, rgb, (tx - 22, cy - GAP_BAND_PX // 2, 16, GAP_BAND_PX))

    def _marker(self, surf: Any, x: float, y: float, r: int, kind: str) -> None:
        """The marker of a robot of ``kind`` (a key of ``ROBOT_RGB``), radius r pixels, at (x, y): a disc (live), a
        square (stuck), a cross (crashed), a disc in a ring (joined)."""
        draw = self._pg.draw
        if kind == "stuck":
            fill, edge = ROBOT_RGB["stuck"]
            rect = (round(x) - r, round(y) - r, 2 * r + 1, 2 * r + 1)
            draw.rect(surf, fill, rect)
            draw.rect(surf, edge, rect, 1)
        elif kind == "crashed":
            x, y, rgb = round(x), round(y), ROBOT_RGB["crashed"][0]
            draw.line(surf, rgb, (x - r, y - r), (x + r, y + r), 3)
            draw.line(surf, rgb, (x - r, y + r), (x + r, y - r), 3)
        else:
            fill, edge = ROBOT_RGB["live"]
            draw.circle(surf, fill, (x, y), r)
            draw.circle(surf, edge, (x, y), r, 1)
            if kind == "joined":
                draw.circle(surf, ROBOT_RGB["joined"][0], (x, y), r + 3, 2)

    def _positions_m(self, b: int) -> NDArray[np.float64]:
        """(N, 2) robot centres of env b in metres (the backend's pose hook)."""
        return np.asarray(self.core.backend.robot_positions_m(b), dtype=np.float64)

    def _draw_carried_body(self, surf: Any, b: int) -> None:
        x, y, a = self.core.backend.body_pose_m(b)
        if abs(x - self._gc[0]) + abs(y - self._gc[1]) + abs(a) < 1e-12:
            return  # at rest: the background shows it
        c, s = math.cos(a), math.sin(a)
        if self._body.is_circle:
            t = np.linspace(0.0, TWO_PI, 96, endpoint=False)
            local = self._body.rad_m * np.stack([np.cos(t), np.sin(t)], axis=1)
        else:
            local = self._body.vertices - self._gc
        world = np.stack([x + c * local[:, 0] - s * local[:, 1], y + s * local[:, 0] + c * local[:, 1]], axis=1)
        outline = self.to_pixels(world).tolist()
        self._pg.draw.polygon(surf, CARRIED_RGB, outline)
        self._pg.draw.lines(surf, BODY_EDGE_RGB, True, outline, 2)
        start, now = self.to_pixels(self._gc).tolist(), self.to_pixels(np.array([x, y])).tolist()
        self._pg.draw.line(surf, GC_RGB, start, now, 1)

    def _draw_gaps(self, surf: Any, b: int) -> None:
        core = self.core
        live = np.flatnonzero(core.live[b])
        n = live.size
        if n == 0:
            return
        cfg = core.config
        ang = core.angle_rad[b]
        a0 = ang[live]
        nxt = core.lnxt[b, live]
        gap = np.where(nxt == live, TWO_PI, np.mod(ang[nxt] - a0, TWO_PI))
        # All bands in one vectorised pass: gap k gets m[k] points along its arc, outer edge then inner edge back.
        m = np.maximum(2, np.ceil(gap / ARC_STEP_RAD).astype(np.int64) + 1)
        first = np.cumsum(m) - m
        local = np.arange(int(m.sum())) - np.repeat(first, m)
        t = np.repeat(a0, m) + np.repeat(gap / (m - 1), m) * local
        cs, sn = np.cos(t), np.sin(t)
        cx, cy = self.to_pixels(self._gc)
        r_in = self._shadow_px - GAP_BAND_PX / 2.0
        r_out = self._shadow_px + GAP_BAND_PX / 2.0
        outer = np.stack([cx + r_out * cs, cy - r_out * sn], axis=1)
        inner = np.stack([cx + r_in * cs, cy - r_in * sn], axis=1)
        goal_bound = goal_bound_rad(n, cfg.delta_rad)
        safe_bound = safe_bound_rad(cfg.theta_rad)
        draw = self._pg.draw
        for k in range(n):
            g = gap[k]
            rgb = GAP_RGB["unsafe" if g > safe_bound else ("goal" if g <= goal_bound else "safe")]
            sl = slice(first[k], first[k] + m[k])
            draw.polygon(surf, rgb, outer[sl].tolist() + inner[sl][::-1].tolist())
        # Shadow robots: a tick across the band at each (sampled) live robot's angle, and a ray from the robot to it.
        keep = np.zeros(n, dtype=bool)
        keep[np.argsort(a0, kind="stable")[::self.marker_stride(n)]] = True  # the robots _draw_robots samples
        live, a0 = live[keep], a0[keep]
        n = live.size
        pos = self.to_pixels(self._positions_m(b)[live]).tolist()
        u = np.stack([np.cos(a0), -np.sin(a0)], axis=1)
        c = np.array([cx, cy])
        tick0 = (c + (r_in - 3) * u).tolist()
        tick1 = (c + (r_out + 3) * u).tolist()
        mid = (c + self._shadow_px * u).tolist()
        for k in range(n):
            draw.line(surf, RAY_RGB, pos[k], mid[k], 1)
            draw.line(surf, GC_RGB, tick0[k], tick1[k], 2)

    def _draw_robots(self, surf: Any, b: int) -> None:
        core = self.core
        shown = core.present[b] | core.crashed[b]
        live = np.flatnonzero(core.live[b])
        stride = self.marker_stride(live.size)
        if stride > 1:  # a crowded ring: every stride-th live robot around it, and every other kind of robot
            shown = shown & ~core.live[b]
            shown[live[np.argsort(core.angle_rad[b, live], kind="stable")][::stride]] = True
            shown |= core.joined[b] & core.live[b]
        idx = np.flatnonzero(shown)
        if idx.size == 0:
            return
        pos = self.to_pixels(self._positions_m(b)[idx])
        r = self._robot_px
        heading = core.backend.robot_headings_rad(b)
        grip = core.backend.grip_mask(b)
        for (x, y), i in zip(pos, idx):
            if core.live[b, i]:
                self._marker(surf, x, y, r, "live")
                if heading is not None:  # a tick from the centre to the rim along the heading (y is down on screen)
                    h = float(heading[i])
                    edge = ROBOT_RGB["live"][1]
                    self._pg.draw.line(surf, edge, (x, y), (x + r * math.cos(h), y - r * math.sin(h)), 2)
                if grip[i]:
                    self._pg.draw.circle(surf, GRIP_RGB, (x, y), r + 2, 2)
                if core.joined[b, i]:
                    self._pg.draw.circle(surf, ROBOT_RGB["joined"][0], (x, y), r + 3 + 2 * int(grip[i]), 2)
            else:
                self._marker(surf, x, y, r, "stuck" if core.present[b, i] else "crashed")

    def _draw_text(self, surf: Any, b: int) -> None:
        left, right = self.overlay_lines(b)
        pad = 6
        lh = self._line_px + 3
        for k, line in enumerate(left):
            surf.blit(self._font.render(line, True, TEXT_RGB), (pad, pad + k * lh))
        w = self.size[0]
        for k, line in enumerate(right):
            if k == 0:
                text = self._font_bold.render(line, True, GAP_RGB["goal" if line == "SAFE" else "unsafe"])
            else:
                text = self._font.render(line, True, TEXT_RGB)
            surf.blit(text, (w - pad - text.get_width(), pad + k * lh))

    def _show(self, surf: Any) -> None:
        pg = self._pg
        # Another renderer closing its window quits the display module; open a new window then.
        if self._window is None or not pg.display.get_init() or pg.display.get_surface() is None:
            pg.display.init()
            self._window = pg.display.set_mode(self.size)
            pg.display.set_caption("swarm_env")
            self._clock = pg.time.Clock()
        self._window.blit(surf, (0, 0))
        pg.event.pump()  # keeps the window responsive; events are left to the caller
        pg.display.flip()
        self._clock.tick(self.fps)


def _main(argv: list[str] | None = None) -> None:
    """Write the docs' example frame: 12 robots on a square after 50 random steps (seed 0)."""
    import argparse

    import swarm_env

    parser = argparse.ArgumentParser(description=_main.__doc__)
    parser.add_argument("path", nargs="?", default="docs/frame.png")
    parser.add_argument("--steps", type=int, default=50)
    args = parser.parse_args(argv)
    env = swarm_env.parallel_env(n_robots=12, body="square", render_mode="rgb_array")
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    for _ in range(args.steps):
        env.step({a: rng.uniform(-1.0, 1.0, 1) for a in env.agents})
    frame = env.render()
    env.close()
    import io

    from PIL import Image

    from swarm_env.io import atomic_write_bytes

    if not args.path.lower().endswith(".png"):
        parser.error(f"the frame is a PNG: give a path ending in .png, got {args.path!r}")
    buf = io.BytesIO()
    Image.fromarray(frame).save(buf, format="PNG")
    try:
        atomic_write_bytes(args.path, buf.getvalue())  # creates the folder
    except OSError as err:
        parser.exit(1, f"cannot write {args.path}: {err.strerror or err} (check that the folder can be created)\n")
    except ValueError as err:  # not a regular file or a new path (a folder, a link, a device, under a file)
        parser.exit(1, f"{err}\n")
    print(f"wrote {args.path} ({frame.shape[1]} x {frame.shape[0]})")


if __name__ == "__main__":
    _main()
