import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from swarm_env.geometry import PRESETS, ConvexBody

TWO_PI = 2 * math.pi


def test_circle_distances_and_speed_limit():
    b = ConvexBody(circle_radius_m=2.0, standoff_m=0.05)
    phi = np.linspace(0, TWO_PI, 7)
    assert np.allclose(b.path_distance_m(phi), 2.05)
    assert np.allclose(b.surface_distance_m(phi), 2.0)
    assert np.allclose(b.speed_limit_radps(phi, 0.2), 0.2 / 2.05)
    assert b.rad_m == 2.0 and np.allclose(b.gc, 0)


def test_square_centroid_rad_and_edge_geometry():
    b = ConvexBody([(0, 0), (2, 0), (2, 2), (0, 2)], standoff_m=0.0)
    assert np.allclose(b.gc, [1, 1])
    assert math.isclose(b.rad_m, math.sqrt(2))
    # Along the normal of an edge, d = h = 1; at a corner, d = sqrt(2).
    assert np.allclose(b.path_distance_m([0.0, math.pi / 2]), 1.0)
    assert np.allclose(b.path_distance_m([math.pi / 4]), math.sqrt(2))
    # omega * h / d^2: at the edge midpoint omega / 1, at 45 degrees omega * 1 / 2
    assert np.allclose(b.speed_limit_radps([0.0, math.pi / 4 - 1e-9], 0.2), [0.2, 0.1])


def test_clockwise_vertices_are_normalised():
    ccw = ConvexBody([(0, 0), (3, 0), (3, 1), (0, 1)])
    cw = ConvexBody([(0, 1), (3, 1), (3, 0), (0, 0)])
    phi = np.linspace(0, TWO_PI, 50)
    assert np.allclose(ccw.path_distance_m(phi), cw.path_distance_m(phi))
    assert ccw.area_m2 > 0 and cw.area_m2 > 0


def test_centroid_is_area_centroid_not_vertex_mean():
    # A triangle-plus-extra-vertex polygon: the vertex mean differs from the area centroid.
    v = [(0, 0), (4, 0), (4, 1), (3.9, 1.1), (0, 1)]
    b = ConvexBody(v)
    assert not np.allclose(b.gc, np.mean(v, axis=0), atol=1e-3)
    # Check against a fine rasterisation of the polygon.
    xs, ys = np.meshgrid(np.linspace(0, 4, 801), np.linspace(0, 1.1, 221))
    pts = np.stack([xs.ravel(), ys.ravel()], 1)
    inside = np.ones(len(pts), bool)
    vv = np.array(b.vertices)
    for k in range(len(vv)):
        a, c = vv[k], vv[(k + 1) % len(vv)]
        inside &= (c[0] - a[0]) * (pts[:, 1] - a[1]) - (c[1] - a[1]) * (pts[:, 0] - a[0]) >= 0
    assert np.allclose(b.gc, pts[inside].mean(0), atol=5e-3)


@pytest.mark.parametrize(
    "verts, words",
    [
        ([(0, 0), (1, 0)], "at least 3"),
        ([(0, 0), (1, 0), (float("nan"), 1)], "finite"),
        ([(0, 0), (1, 0), (2, 0)], "zero area"),
        ([(0, 0), (2, 0), (1, 0.2), (2, 2), (0, 2)], "not convex"),
        ([(0, 0), (2, 2), (2, 0), (0, 2)], "zero area|not convex"),  # a bow-tie
        ([(math.cos(t), math.sin(t)) for t in np.arange(5) * 4 * math.pi / 5], "self-intersecting"),  # pentagram
    ],
)
def test_invalid_polygons_raise_with_reason(verts, words):
    with pytest.raises(ValueError, match=words):
        ConvexBody(verts)


def test_unknown_preset():
    with pytest.raises(ValueError, match="unknown body preset"):
        ConvexBody.preset("hexagon")


@pytest.mark.parametrize("name", PRESETS)
def test_presets_have_requested_radius(name):
    b = ConvexBody.preset(name, radius_m=2.0, aspect=3.0, sides=7, seed=3)
    assert math.isclose(b.rad_m, 2.0, rel_tol=1e-9)
    phi = np.linspace(0, TWO_PI, 200, endpoint=False)
    d = b.surface_distance_m(phi)
    assert np.all(d <= 2.0 + 1e-9) and np.all(d > 0)


def test_random_polygon_is_reproducible_and_differs_by_seed():
    a, b, c = (ConvexBody.preset("random", seed=s) for s in (1, 1, 2))
    assert a == b and a != c


@given(st.integers(0, 50), st.floats(0.0, 0.3))
def test_robot_positions_are_at_the_standoff(seed, standoff):
    b = ConvexBody.preset("random", radius_m=2.0, seed=seed, standoff_m=standoff)
    phi = np.random.default_rng(seed).uniform(0, TWO_PI, 64)
    p = b.robot_position_m(phi)
    # Each robot's centre is outside the body at distance >= standoff from every edge line it faces, and on the
    # (mitred) offset of the edge its ray hits: its distance to that edge's line is exactly the standoff.
    rel = p - b.gc
    assert np.allclose(np.arctan2(rel[:, 1], rel[:, 0]) % TWO_PI, phi % TWO_PI)
    k = b._edge_of(phi)
    n = np.stack([np.cos(b.path_normal_angle[k]), np.sin(b.path_normal_angle[k])], 1)
    dist_to_line = np.einsum("ij,ij->i", rel, n) - b._surface_h_m[k]
    assert np.allclose(dist_to_line, standoff, atol=1e-9)
    assert np.all(b.path_distance_m(phi) >= b.surface_distance_m(phi) + standoff - 1e-9)


@settings(max_examples=15)
@given(st.sampled_from(["square", "triangle", "rectangle", "random"]), st.integers(0, 20))
def test_travel_time_map_is_exact_integral_of_inverse_speed(name, seed):
    body = ConvexBody.preset(name, radius_m=2.0, aspect=3.0, seed=seed, standoff_m=0.05)
    omega, tau = 0.2, 0.1
    tt = body.travel_time(omega, tau)
    assert tt.forward(np.array(0.0)) == pytest.approx(0.0, abs=1e-12)
    # The speed limit jumps at the path's corners (h changes), so integrate with a fine midpoint rule.
    phi = np.linspace(-1.0, 8.0, 400_001)
    mid = 0.5 * (phi[1:] + phi[:-1])
    speed = np.minimum(tau, body.speed_limit_radps(mid, omega))
    numeric = np.concatenate([[0], np.cumsum(np.diff(phi) / speed)])
    exact = tt.forward(phi) - tt.forward(phi[0])
    assert np.allclose(exact, numeric, rtol=1e-4, atol=2e-3)
    assert np.allclose(tt.inverse(tt.forward(phi)), phi, atol=1e-9)
    assert tt.forward(np.array(TWO_PI)) == pytest.approx(tt.period_s)


def test_the_kernel_sector_search_and_its_array_form_agree():
    """``ring.sector_of`` (numba, for kernels) and ``ring.sector_index`` (numpy) are the one sector rule twice."""
    from swarm_env.ring import sector_index, sector_of

    kernel = sector_of  # numba-compiled, called from Python here
    rng = np.random.default_rng(0)
    for body in (ConvexBody.preset("square"), ConvexBody.preset("triangle"), ConvexBody.preset("random", seed=7)):
        v = body.path_vertex_angle
        phis = np.concatenate([rng.uniform(0, 2 * np.pi, 500), v, np.nextafter(v, -np.inf) % (2 * np.pi)])
        assert np.array_equal(sector_index(phis, v), [kernel(p, v) for p in phis])
