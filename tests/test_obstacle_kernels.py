"""The obstacle kernels (:mod:`swarm_env.kernels.obstacles`) against the numpy path, to the bit: the
nearest obstacle of every robot (f_O, the observation) and the sampled-data obstacle rows of the
filter, over positions on, near, inside and beyond segments and discs, at end points and centres,
with coasting segments that cross, touch, run parallel to or along a wall."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from swarm_env import SwarmConfig
from swarm_env.base_model import base_forces, nearest_obstacles, obstacle_force
from swarm_env.cbf.constraints import sampled_obstacle_rows
from swarm_env.core import SwarmCore
from swarm_env.kernels import jit
from swarm_env.obstacles import Circle, Obstacle, Segment, kernel_obstacles, nearest_obstacle

needs_numba = pytest.mark.skipif(not jit.HAVE_NUMBA, reason="numba not installed (or disabled)")

coord = st.floats(-6.0, 6.0, allow_nan=False, allow_infinity=False)
tiny = st.sampled_from([0.0, -0.0, 1e-300, -1e-12, 1e-9, 1e-6 - 1e-12, 0.25, 0.5, 1.0])


def _bits(a):
    a = np.asarray(a)
    return a.view(np.uint8) if a.dtype == np.bool_ else a.astype(np.float64).view(np.int64)


def _same(got, want):
    for g, w in zip(got, want, strict=True):
        assert np.asarray(g).shape == np.asarray(w).shape
        np.testing.assert_array_equal(_bits(g), _bits(w))


@st.composite
def segments(draw):
    start = (draw(coord), draw(coord))
    kind = draw(st.sampled_from(["free", "vertical", "horizontal", "short"]))
    if kind == "vertical":
        end = (start[0], draw(coord))
    elif kind == "horizontal":
        end = (draw(coord), start[1])
    elif kind == "short":
        end = (start[0] + draw(st.sampled_from([1e-9, 1e-6, 1e-3])), start[1] - draw(st.sampled_from([0.0, 1e-7])))
    else:
        end = (draw(coord), draw(coord))
    e = np.subtract(end, start)
    if e @ e == 0:  # a Segment refuses a zero length (its squared length underflows for subnormal ones)
        end = (start[0] + 1.0, start[1])
    return Segment(start, end)


circles = st.builds(lambda x, y, r: Circle((x, y), r), coord, coord, st.floats(1e-3, 3.0))
obstacle_sets = st.lists(st.one_of(segments(), segments(), circles), min_size=1, max_size=4)


@st.composite
def points_near(draw, obstacles, n):
    """n positions: anywhere, on an obstacle (end points, interior, rim, centre), just off it, on a
    wall's line beyond its ends, deep inside a disc."""
    out = []
    for _ in range(n):
        obs = draw(st.sampled_from(obstacles))
        how = draw(st.sampled_from(["any", "on", "near", "line", "anchor"]))
        t = draw(st.one_of(tiny, st.floats(-0.5, 1.5)))
        off = draw(tiny) * draw(st.sampled_from([1.0, -1.0]))
        if how == "any":
            p = np.array([draw(coord), draw(coord)])
        elif isinstance(obs, Segment):
            e = obs.end - obs.start
            normal = np.array([-e[1], e[0]]) / np.hypot(*e)
            if how == "anchor":
                p = (obs.start, obs.end)[draw(st.integers(0, 1))].copy()
            elif how == "line":
                p = obs.start + (1.0 + abs(t)) * e
            else:
                p = obs.start + min(max(t, 0.0), 1.0) * e + (off if how == "near" else 0.0) * normal
        else:
            ang = draw(st.floats(-np.pi, np.pi))
            unit = np.array([np.cos(ang), np.sin(ang)])
            if how == "anchor":
                p = obs.center.copy()
            else:
                r = obs.radius * (abs(t) if how == "line" else 1.0) + (off if how == "near" else 0.0)
                p = obs.center + r * unit
        out.append(p)
    return np.array(out)


@st.composite
def states(draw):
    """(obstacles, positions (batch, robots, 2), velocities): coasting segments at rest, free, aimed at
    an obstacle's end point or centre, along or across a wall."""
    obstacles = draw(obstacle_sets)
    bsz, n = draw(st.integers(1, 3)), draw(st.integers(2, 7))
    pos = draw(points_near(obstacles, bsz * n)).reshape(bsz, n, 2)
    vel = np.zeros_like(pos)
    tau = SwarmConfig().m / SwarmConfig().eta
    for idx in np.ndindex(bsz, n):
        obs = draw(st.sampled_from(obstacles))
        how = draw(st.sampled_from(["rest", "free", "aim", "along", "across"]))
        scale = draw(st.sampled_from([1e-6, 0.1, 1.0, 10.0]))
        if how == "free":
            vel[idx] = (draw(coord) * scale, draw(coord) * scale)
        elif how == "aim":  # the coasting point exactly at an end point or the centre
            target = obs.center if isinstance(obs, Circle) else (obs.start, obs.end)[draw(st.integers(0, 1))]
            vel[idx] = (target - pos[idx]) / tau
        elif how in ("along", "across") and isinstance(obs, Segment):
            e = obs.end - obs.start
            vel[idx] = scale * (e if how == "along" else np.array([-e[1], e[0]]))
        elif how != "rest":
            vel[idx] = scale * (obs.center - pos[idx])
    return obstacles, pos, vel


@needs_numba
def test_the_kernels_apply_to_circles_and_segments_only():
    assert kernel_obstacles((Segment((0, 0), (1, 0)), Circle((2, 2), 1.0))) is not None
    assert kernel_obstacles(()) is None

    class Wall(Segment):
        pass

    class Post(Obstacle):
        def nearest_point(self, positions):
            return np.zeros_like(positions)

    assert kernel_obstacles((Segment((0, 0), (1, 0)), Wall((0, 1), (1, 1)))) is None
    assert kernel_obstacles((Post(),)) is None


@needs_numba
@settings(max_examples=300, deadline=None)
@given(states())
def test_nearest_obstacle_is_the_numpy_one_to_the_bit(state):
    obstacles, pos, _ = state
    _same(nearest_obstacle(obstacles, pos), nearest_obstacle(obstacles, pos, numba=False))
    cfg = SwarmConfig(n_robots=pos.shape[1], obstacles=tuple(obstacles))
    want = obstacle_force(cfg, pos)  # its own nearest_obstacle
    _same([obstacle_force(cfg, pos, nearest_obstacle(obstacles, pos))], [want])


@needs_numba
@settings(max_examples=300, deadline=None)
@given(states(), st.floats(0.05, 50.0), st.sampled_from([0.0, 0.25, 0.4]), st.booleans())
def test_sampled_obstacle_rows_are_the_numpy_ones_to_the_bit(state, gamma, r_o, box):
    obstacles, pos, vel = state
    cfg = SwarmConfig(n_robots=pos.shape[1], obstacles=tuple(obstacles))
    g = np.full(pos.shape[0], gamma)
    u_max = cfg.u_max if box else None
    got = sampled_obstacle_rows(cfg, pos, vel, g, r_o, u_max)
    _same(got, sampled_obstacle_rows(cfg, pos, vel, g, r_o, u_max, numba=False))


@needs_numba
def test_rows_outside_the_safe_set_and_at_the_boundary_are_the_numpy_ones():
    """Robots inside a disc, on a wall, within the round-off band of r_o: the recovery branch."""
    disc, wall = Circle((0.0, 0.0), 1.0), Segment((2.0, -1.0), (2.0, 1.0))
    pos = np.array([[[0.0, 0.0], [0.5, 0.1], [1.0, 0.0], [1.2 - 5e-7, 0.0], [2.0, 0.3], [2.0, 1.0], [1.8, 2.0]]])
    vel = np.array([[[0.0, 0.0], [1.0, 0.0], [-3.0, 0.0], [0.0, 0.0], [0.0, 2.0], [0.0, -1.0], [1.0, -5.0]]])
    cfg = SwarmConfig(n_robots=7, obstacles=(disc, wall))
    for r_o in (0.0, 0.2):
        for u_max in (cfg.u_max, None):
            got = sampled_obstacle_rows(cfg, pos, vel, np.array([5.0]), r_o, u_max)
            _same(got, sampled_obstacle_rows(cfg, pos, vel, np.array([5.0]), r_o, u_max, numba=False))
            assert (got[2] < 0).any()  # the recovery branch ran


def test_the_core_caches_the_nearest_obstacle_until_the_state_changes():
    cfg = SwarmConfig(n_robots=6, obstacles=(Segment((3.0, -2.0), (3.0, 2.0)), Circle((-3.0, 0.0), 0.5)))
    core = SwarmCore(cfg, batch_size=2)
    core.reset(np.random.default_rng(3))
    first = nearest_obstacles(core)
    assert nearest_obstacles(core) is first
    _same(first, nearest_obstacle(cfg.obstacles, core.positions, numba=False))
    f_O = base_forces(core).f_O
    _same([f_O], [obstacle_force(cfg, core.positions)])
    core.step(np.ones((2, 6, 2)))
    assert core.cache.obstacles is None
    _same(nearest_obstacles(core), nearest_obstacle(cfg.obstacles, core.positions, numba=False))
