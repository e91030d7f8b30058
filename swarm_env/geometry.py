"""The rigid body the robots gather around: a convex polygon (or a circle) and its shadow circle.

All planning happens on angles around the body's centre of gravity ``gc`` (the paper's shadow robots on the
circle C = (gc, rad)). A robot's centre runs on the *path*: the body grown outward by the robot's radius (the
standoff), with mitred corners, so a robot touches the edge it stands on. On a circle the path is the circle of
radius ``rad + standoff``.

Speed mapping (docs/paper.md, slip 1): a robot at distance ``d`` from gc, driving at linear speed ``omega`` along a path
edge whose line lies at distance ``h`` from gc, turns around gc at ``omega * h / d**2`` rad/s. On an edge with
outward normal angle ``a``, ``d = h / cos(phi - a)``, so the limit is ``omega * cos(phi - a)**2 / h``.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from swarm_env import checks
from swarm_env.ring import TWO_PI, sector_index

MIN_LENGTH_M, MAX_LENGTH_M = 1e-6, 1e6
"""Range of a body's size (the radius of its enclosing circle) and of vertex coordinates, metres: beyond it areas,
distances and speed limits would overflow or lose every digit."""
PRESETS = ("circle", "triangle", "square", "rectangle", "ngon", "random")


def _polygon_area_centroid(v: NDArray[np.float64]) -> tuple[float, NDArray[np.float64]]:
    """Signed area and area centroid of a simple polygon given by its vertices (E, 2)."""
    x, y = v[:, 0], v[:, 1]
    xn, yn = np.roll(x, -1), np.roll(y, -1)
    cross = x * yn - xn * y
    area = 0.5 * float(cross.sum())
    if area == 0.0:
        return 0.0, v.mean(axis=0)
    cx = float(((x + xn) * cross).sum()) / (6.0 * area)
    cy = float(((y + yn) * cross).sum()) / (6.0 * area)
    return area, np.array([cx, cy])


def _convex_hull(points: NDArray[np.float64]) -> NDArray[np.float64]:
    """Counter-clockwise convex hull (Andrew's monotone chain) of points (M, 2)."""
    pts = sorted(map(tuple, points))

    def half(seq: list[tuple[float, float]]) -> list[tuple[float, float]]:
        out: list[tuple[float, float]] = []
        for p in seq:
            while len(out) >= 2:
                (ax, ay), (bx, by) = out[-2], out[-1]
                if (bx - ax) * (p[1] - ay) - (by - ay) * (p[0] - ax) > 0:
                    break
                out.pop()
            out.append(p)
        return out

    lower, upper = half(pts), half(pts[::-1])
    return np.array(lower[:-1] + upper[:-1], dtype=np.float64)


class ConvexBody:
    """A convex rigid body: a polygon given by its vertices, or a circle.

    Parameters
    ----------
    vertices : (E, 2) array_like of float, optional
        Polygon vertices in metres, in either orientation (normalised to counter-clockwise). Collinear vertices are
        dropped. Exactly one of ``vertices`` and ``circle_radius_m`` must be given.
    circle_radius_m : float, optional
        Radius of a circular body in metres, centred at the origin.
    standoff_m : float
        Distance from the body's surface to a robot's centre (the robot radius), metres.
    name : str
        A label used in records and plots.

    Attributes
    ----------
    gc : (2,) ndarray
        Centre of gravity of the uniform body (area centroid), metres.
    rad_m : float
        Radius of the enclosing shadow circle: the largest distance from gc to a vertex, metres.
    is_circle : bool
    vertices : (E, 2) ndarray
        Counter-clockwise vertices in metres (empty for a circle).
    """

    def __init__(
        self,
        vertices: ArrayLike | None = None,
        *,
        circle_radius_m: float | None = None,
        standoff_m: float = 0.0,
        name: str = "polygon",
    ) -> None:
        standoff = checks.finite(standoff_m, "standoff_m", lo=0.0, hi=MAX_LENGTH_M, unit="metres")
        self.name = name
        self.standoff_m = standoff
        if (vertices is None) == (circle_radius_m is None):
            raise ValueError("give exactly one of vertices=... (a polygon) or circle_radius_m=... (a circle)")
        if circle_radius_m is not None:
            checks.finite(circle_radius_m, "circle_radius_m", lo=MIN_LENGTH_M, hi=MAX_LENGTH_M, unit="metres")
            self.is_circle = True
            self.name = "circle" if name == "polygon" else name
            self.vertices = np.zeros((0, 2))
            self.gc = np.zeros(2)
            self.rad_m = float(circle_radius_m)
            self.area_m2 = math.pi * self.rad_m**2
            # The kernels treat the circle as one "edge" that is always perpendicular to the ray.
            self.path_vertex_angle = np.zeros(1)
            self.path_normal_angle = np.zeros(1)
            self.path_h_m = np.array([self.rad_m + self.standoff_m])
            return
        self.is_circle = False
        v = self._validated_vertices(vertices)
        area, gc = _polygon_area_centroid(v)
        self.vertices = v
        self.gc = gc
        self.area_m2 = float(area)
        rel = v - gc
        self.rad_m = float(np.max(np.hypot(rel[:, 0], rel[:, 1])))
        # Edge k runs from vertex k to vertex k+1; its outward normal (counter-clockwise polygon) is (dy, -dx).
        e = np.roll(rel, -1, axis=0) - rel
        normals = np.stack([e[:, 1], -e[:, 0]], axis=1) / np.hypot(e[:, 0], e[:, 1])[:, None]
        h = np.einsum("ij,ij->i", normals, rel)  # distance from gc to each edge line, > 0 for a convex body
        # Mitred offset: path vertex k is where the offset lines of edges k-1 and k meet.
        n_prev = np.roll(normals, 1, axis=0)
        path_v = rel + self.standoff_m * (n_prev + normals) / (1.0 + np.einsum("ij,ij->i", n_prev, normals))[:, None]
        ang = np.mod(np.arctan2(path_v[:, 1], path_v[:, 0]), TWO_PI)
        start = int(np.argmin(ang))  # store edges sorted by the angle at which they start
        order = np.roll(np.arange(len(v)), -start)
        self.path_vertex_angle = ang[order]
        self.path_normal_angle = np.arctan2(normals[order, 1], normals[order, 0])
        self.path_h_m = h[order] + self.standoff_m
        self._surface_h_m = h[order]

    @staticmethod
    def _validated_vertices(vertices: ArrayLike) -> NDArray[np.float64]:
        try:
            v = np.asarray(vertices, dtype=np.float64)
        except (TypeError, ValueError) as err:
            raise ValueError(f"body vertices must be an (E, 2) array of numbers in metres: {err}") from None
        if v.ndim != 2 or v.shape[1] != 2:
            raise ValueError(f"body vertices must have shape (E, 2), got {v.shape}")
        if len(v) < 3:
            raise ValueError(f"a polygon needs at least 3 vertices, got {len(v)}; use body='circle' for a disc")
        if not np.all(np.isfinite(v)):
            raise ValueError("body vertices must be finite numbers (found NaN or inf)")
        if np.abs(v).max() > MAX_LENGTH_M:
            raise ValueError(f"body vertices must lie within {MAX_LENGTH_M:g} m of the origin")
        scale = float(np.ptp(v, axis=0).max())
        if scale < MIN_LENGTH_M:
            raise ValueError(f"the polygon is smaller than {MIN_LENGTH_M:g} m; give its vertices in metres")
        area, _ = _polygon_area_centroid(v)
        if abs(area) <= 1e-12 * max(scale, 1e-300) ** 2:
            raise ValueError("the polygon has zero area (collinear or repeated vertices); give a proper convex polygon")
        if area < 0:
            v = v[::-1].copy()
        # Drop repeated and collinear vertices, then every turn must be a strict left turn.
        keep = []
        for k in range(len(v)):
            a, b, c = v[k - 1], v[k], v[(k + 1) % len(v)]
            cross = (b[0] - a[0]) * (c[1] - b[1]) - (b[1] - a[1]) * (c[0] - b[0])
            if np.hypot(*(b - a)) <= 1e-12 * scale:
                continue  # repeated vertex
            if abs(cross) <= 1e-12 * scale**2 and np.dot(b - a, c - b) > 0:
                continue  # collinear, on the way
            keep.append(k)
        v = v[keep]
        if len(v) < 3:
            raise ValueError("the polygon has fewer than 3 distinct corners; give a proper convex polygon")
        e = np.roll(v, -1, axis=0) - v
        cross = e[:, 0] * np.roll(e[:, 1], -1) - e[:, 1] * np.roll(e[:, 0], -1)
        if np.any(cross <= 0):
            raise ValueError(
                "the polygon is not convex (a vertex turns the wrong way); give the vertices of a convex polygon "
                "in order around its boundary, or use body='random' for a random convex one"
            )
        turning = float(np.sum(np.arctan2(cross, np.einsum("ij,ij->i", e, np.roll(e, -1, axis=0)))))
        if abs(turning - TWO_PI) > 1e-6:
            raise ValueError(
                "the polygon is self-intersecting (its boundary winds around more than once); give the vertices "
                "of a convex polygon in order around its boundary"
            )
        return v

    # ------------------------------------------------------------------ presets
    @classmethod
    def preset(
        cls,
        name: str,
        *,
        radius_m: float = 2.0,
        aspect: float = 2.0,
        sides: int = 6,
        seed: int = 0,
        standoff_m: float = 0.0,
    ) -> ConvexBody:
        """A named body whose enclosing circle has radius ``radius_m`` (metres) about its centre of gravity.

        ``circle``; ``triangle`` (equilateral); ``square``; ``rectangle`` (width / height = ``aspect``);
        ``ngon`` (regular, ``sides`` corners); ``random`` (the convex hull of 12 random points, from ``seed``).
        """
        if name not in PRESETS:
            raise ValueError(f"unknown body preset {name!r}; choose one of {', '.join(PRESETS)} or give vertices")
        radius_m = checks.finite(radius_m, "the body radius", lo=MIN_LENGTH_M, hi=MAX_LENGTH_M, unit="metres")
        if name == "circle":
            return cls(circle_radius_m=radius_m, standoff_m=standoff_m, name="circle")
        if name in ("triangle", "square", "ngon"):
            k = {"triangle": 3, "square": 4}.get(name, sides)
            if not (checks.is_int(k) and k >= 3):
                raise ValueError(f"a regular polygon needs an integer number of sides >= 3, got {k!r}")
            t = math.pi / 2 + TWO_PI * np.arange(k) / k
            if k % 2 == 0:
                t = t + math.pi / k  # flat bottom, like a square standing on an edge
            v = radius_m * np.stack([np.cos(t), np.sin(t)], axis=1)
            label = name if name != "ngon" else f"ngon{k}"
            return cls(v, standoff_m=standoff_m, name=label)
        if name == "rectangle":
            aspect = checks.positive(aspect, "the rectangle's aspect", unit="width / height")
            half_diag = radius_m
            hh = half_diag / math.sqrt(1 + aspect**2)
            hw = aspect * hh
            v = [(-hw, -hh), (hw, -hh), (hw, hh), (-hw, hh)]
            return cls(v, standoff_m=standoff_m, name=f"rectangle{aspect:g}")
        rng = np.random.default_rng(seed)
        pts = rng.uniform(-1.0, 1.0, size=(12, 2))
        hull = _convex_hull(pts)
        _, gc = _polygon_area_centroid(hull)
        hull = hull - gc
        hull *= radius_m / np.max(np.hypot(hull[:, 0], hull[:, 1]))
        return cls(hull, standoff_m=standoff_m, name=f"random{seed}")

    # ------------------------------------------------------------------ queries
    def _edge_of(self, phi: NDArray[np.float64]) -> NDArray[np.intp]:
        return sector_index(phi, self.path_vertex_angle)

    def path_distance_m(self, phi_rad: ArrayLike) -> NDArray[np.float64]:
        """d(phi): distance from gc to a robot's centre at angle phi (surface plus standoff), metres."""
        phi = np.asarray(phi_rad, dtype=np.float64)
        if self.is_circle:
            return np.full(phi.shape, self.path_h_m[0])
        k = self._edge_of(phi)
        return self.path_h_m[k] / np.cos(phi - self.path_normal_angle[k])

    def surface_distance_m(self, phi_rad: ArrayLike) -> NDArray[np.float64]:
        """Distance from gc to the body's own boundary along the ray at angle phi, metres (no standoff)."""
        phi = np.asarray(phi_rad, dtype=np.float64)
        if self.is_circle:
            return np.full(phi.shape, self.rad_m)
        # Among edge lines the ray crosses going outward, the boundary is the nearest one.
        u = np.stack([np.cos(phi), np.sin(phi)], axis=-1)
        n = np.stack([np.cos(self.path_normal_angle), np.sin(self.path_normal_angle)], axis=1)
        c = u @ n.T
        with np.errstate(divide="ignore"):
            t = np.where(c > 1e-15, self._surface_h_m / np.where(c > 1e-15, c, 1.0), np.inf)
        return t.min(axis=-1)

    def robot_position_m(self, phi_rad: ArrayLike) -> NDArray[np.float64]:
        """World position (..., 2) in metres of a robot's centre at angle phi on the path."""
        phi = np.asarray(phi_rad, dtype=np.float64)
        d = self.path_distance_m(phi)
        return self.gc + d[..., None] * np.stack([np.cos(phi), np.sin(phi)], axis=-1)

    def speed_limit_radps(self, phi_rad: ArrayLike, max_speed_mps: float) -> NDArray[np.float64]:
        """The angular speed omega * h / d**2 (rad/s) a robot at angle phi reaches at linear speed omega (m/s)."""
        phi = np.asarray(phi_rad, dtype=np.float64)
        if self.is_circle:
            return np.full(phi.shape, max_speed_mps / self.path_h_m[0])
        k = self._edge_of(phi)
        return max_speed_mps * np.cos(phi - self.path_normal_angle[k]) ** 2 / self.path_h_m[k]

    def min_separation_rad(self, robot_radius_m: float) -> float:
        """Least angle between two robot centres that keeps them 2 * robot_radius_m apart anywhere on the path.

        The chord between two points at angular distance a, both at distance >= d_min from gc, is at least
        2 * d_min * sin(a / 2) only on a circle; on a polygon the points may lie at different distances, so we use
        the conservative arc 2 * asin(r / d_min) with d_min the path's smallest distance from gc.
        """
        d_min = float(self.path_h_m.min())
        if robot_radius_m <= 0:
            return 0.0
        return 2.0 * math.asin(min(1.0, robot_radius_m / d_min))

    def travel_time(self, max_speed_mps: float, max_angular_speed_radps: float) -> PathTravelTime:
        """The exact travel-time map of this path for a robot limited to omega (m/s) and tau (rad/s)."""
        return PathTravelTime(self, max_speed_mps, max_angular_speed_radps)

    def __repr__(self) -> str:
        shape = "circle" if self.is_circle else f"{len(self.vertices)} vertices"
        return f"ConvexBody({self.name!r}, {shape}, rad_m={self.rad_m:.4g}, standoff_m={self.standoff_m:.4g})"

    def __eq__(self, other: object) -> bool:
        return (
            isinstance(other, ConvexBody)
            and self.is_circle == other.is_circle
            and self.standoff_m == other.standoff_m
            and self.rad_m == other.rad_m
            and np.array_equal(self.vertices, other.vertices)
        )

    __hash__ = None  # type: ignore[assignment]


class PathTravelTime:
    """Exact travel-time map F(phi) of a body's path: seconds to go counter-clockwise from angle 0 to phi.

    The angular speed limit at phi is min(tau, omega * cos(u)**2 / h) with u = phi - a on the edge with normal
    angle a, so the time density is max(1/tau, h / (omega * cos(u)**2)): the tau cap binds where
    cos(u)**2 > h * tau / omega. Both pieces integrate in closed form (h * tan(u) / omega and u / tau), so F and its
    inverse are exact. F(phi + 2*pi) = F(phi) + F(2*pi). Used by the lower bound of the time to the goal state.
    """

    def __init__(self, body: ConvexBody, max_speed_mps: float, max_angular_speed_radps: float) -> None:
        if not (max_speed_mps > 0 and max_angular_speed_radps > 0):
            raise ValueError("speed limits must be > 0")
        self.omega = float(max_speed_mps)
        self.tau = float(max_angular_speed_radps)
        if body.is_circle:
            self.constant_radps: float | None = min(self.tau, self.omega / float(body.path_h_m[0]))
            self.period_s = TWO_PI / self.constant_radps
            return
        self.constant_radps = None
        self.start = body.path_vertex_angle.copy()  # edge k covers [start[k], start[k+1]) (the last wraps)
        self.end = np.append(self.start[1:], self.start[0] + TWO_PI)
        self.a = body.path_normal_angle.copy()
        self.h = body.path_h_m.copy()
        c = np.clip(self.h * self.tau / self.omega, 0.0, 1.0)
        self.uc = np.arccos(np.sqrt(c))  # |u| < uc: the tau cap binds
        u0 = self._wrap(self.start - self.a)
        u1 = u0 + (self.end - self.start)
        self.u0 = u0
        self.h_u0 = self._H(np.arange(len(self.h)), u0)
        dur = self._H(np.arange(len(self.h)), u1) - self.h_u0
        self.cum = np.concatenate([[0.0], np.cumsum(dur)])  # time from start[0] to start[k]
        self.period_s = float(self.cum[-1])
        # Offset so that F(0) = 0: angle 0 lies on the last edge (it wraps) at start[0] + 2*pi - 2*pi.
        self._f0 = self._base(np.array([TWO_PI]))[0] - self.period_s

    @staticmethod
    def _wrap(x: NDArray[np.float64]) -> NDArray[np.float64]:
        return np.mod(x + math.pi, TWO_PI) - math.pi

    def _H(self, k: NDArray[np.intp], u: NDArray[np.float64]) -> NDArray[np.float64]:
        """Antiderivative of the time density on edge k at local angle u (seconds, continuous in u)."""
        h, uc = self.h[k], self.uc[k]
        lo = h * np.tan(np.minimum(u, -uc)) / self.omega
        mid = (np.clip(u, -uc, uc) + uc) / self.tau
        hi = h * (np.tan(np.maximum(u, uc)) - np.tan(uc)) / self.omega
        return lo + mid + hi

    def _H_inv(self, k: NDArray[np.intp], t: NDArray[np.float64]) -> NDArray[np.float64]:
        h, uc = self.h[k], self.uc[k]
        t_lo = -h * np.tan(uc) / self.omega  # H(-uc)
        t_hi = t_lo + 2 * uc / self.tau  # H(uc)
        u_lo = np.arctan(np.minimum(t, t_lo) * self.omega / h)
        u_mid = -uc + (np.clip(t, t_lo, t_hi) - t_lo) * self.tau
        u_hi = np.arctan(np.tan(uc) + np.maximum(t - t_hi, 0.0) * self.omega / h)
        return np.where(t < t_lo, u_lo, np.where(t > t_hi, u_hi, u_mid))

    def _base(self, phi: NDArray[np.float64]) -> NDArray[np.float64]:
        """Time from start[0] to phi, for phi in [start[0], start[0] + 2*pi]."""
        k = np.clip(np.searchsorted(self.start, phi, side="right") - 1, 0, len(self.h) - 1)
        u = self.u0[k] + (phi - self.start[k])
        return self.cum[k] + self._H(k, u) - self.h_u0[k]

    def forward(self, phi_rad: ArrayLike) -> NDArray[np.float64]:
        """F(phi) in seconds, for any real phi (radians)."""
        phi = np.asarray(phi_rad, dtype=np.float64)
        if self.constant_radps is not None:
            return phi / self.constant_radps
        turns = np.floor((phi - self.start[0]) / TWO_PI)
        rest = phi - turns * TWO_PI
        return self._base(rest) + turns * self.period_s - self._f0

    def inverse(self, t_s: ArrayLike) -> NDArray[np.float64]:
        """The angle phi (radians) with F(phi) = t."""
        t = np.asarray(t_s, dtype=np.float64)
        if self.constant_radps is not None:
            return t * self.constant_radps
        tt = t + self._f0
        turns = np.floor(tt / self.period_s)
        rest = tt - turns * self.period_s
        k = np.clip(np.searchsorted(self.cum, rest, side="right") - 1, 0, len(self.h) - 1)
        u = self._H_inv(k, rest - self.cum[k] + self.h_u0[k])
        return self.start[k] + (u - self.u0[k]) + turns * TWO_PI
