r"""The decentralized CBF constraints of section 3.2, built for every robot of every swarm at once.

Derivation (robot i, neighbour j). Let q1 = x_ij = x_j - x_i, q2 = v_j - v_i, r = ||q1||,
n = q1 / r and s = q2 . n. The safety function (9) is

    h(q) = r + s T_c - r_s.

Its gradient: dh/dq1 = n + (T_c / r) (q2 - s n) (the derivative of q2 . q1 / ||q1||), and
dh/dq2 = T_c n. The relative dynamics (10) are q1' = q2, q2' = -(eta/m) q2 + (u_j - u_i) / m, so

    L_f h = dh/dq1 . q2 + dh/dq2 . (-(eta/m) q2) = s + (T_c / r) (||q2||^2 - s^2) - (eta/m) T_c s,
    L_g h = dh/dq2 . (1/m) = (T_c / m) n^T.

Robot i's share (12) of constraint (11), L_f h - 2 L_g h u_i + gamma h >= 0, is the halfplane

    (2 T_c / m) n . u_i <= L_f h + gamma h.

Obstacles (beyond the paper), one row per obstacle within sensing range. With r the robot's
signed distance to the obstacle (negative inside a solid one), n = -n_out the unit normal towards
it and s = dr/dt = n_out . v_i (static obstacle), q2' = -(eta/m) q2 - u_i / m and the whole term
belongs to robot i (no factor 2): (T_c / m) n . u_i <= L_f h + gamma h, with h = r + s T_c - r_o. The curvature term
(T_c / r)(||q2||^2 - s^2) is dropped for obstacles: it is exact for a point and zero for a flat
wall, and dropping it is the conservative choice for every convex obstacle.

Every row is divided by the norm of its left-hand side (2 T_c / m, resp. T_c / m), so all rows are
unit normals with right-hand sides in newtons. This leaves the halfplanes unchanged but makes the QP
well scaled (the raw rows have norm 0.04 against right-hand sides of O(1-10), which is what makes
Clarabel stall on some states). The actuator box |u_x|, |u_y| <= u_max adds four rows.

Condition "sampled": a sampled-data CBF, exact under the zero-order hold
-------------------------------------------------------------------------
Eq. (12) constrains the continuous-time derivative of h at the sample, but the input is then held
for T_c: a policy that uses the whole actuator box (u_max / eta = 10 m/s: 0.2 m per period) can
cross r_s between two samples, and with eta = 5 the decentralized QP can be infeasible. The
"sampled" condition is built on the exact zero-order hold the core integrates instead.

*Coasting point.* With a = eta / m, alpha = exp(-a T_c), c_v = (1 - alpha) / a and
c_u = (T_c - c_v) / eta, one period maps x' = x + c_v v + c_u u, v' = alpha v + (1 - alpha) u / eta.
The coasting point z = x + (m / eta) v (where a robot stops if u = 0 from now on) is a single
integrator: z' = z + (T_c / eta) u, because c_v + alpha m / eta = m / eta and
c_u + (1 - alpha) m / eta^2 = T_c / eta. With u = 0 the robot slides along the straight segment from
x to z, and a pair's relative position p = x_j - x_i slides along [p, zeta], zeta = z_j - z_i.

*Barrier.* Let c be the point of the segment [p, zeta] nearest to the origin and
h = ||c|| - r_s: the pair is safe, now and for as long as both coast, iff h >= 0. The set {h >= 0}
is forward invariant under u = 0 (the new segment is part of the old one), and u = 0 is inside the
actuator box, so a QP that contains u = 0 is never infeasible from a safe state.

*Rows.* With n = c / ||c||, every point y of the segment has n . y >= ||c|| (c is the nearest point
of a convex set). The halfplane H = {y : n . y >= R}, R = r_s + (1 - min(gamma T_c, 1)) (||c|| - r_s),
lies at distance R >= r_s from the origin, so if both ends of the next segment are in H the pair is
safe at the next sample. Both ends are affine in u_j - u_i:

    p'    = p + c_v q + c_u (u_j - u_i),      n . p'    >= R,
    zeta' = zeta + (T_c / eta) (u_j - u_i),   n . zeta' >= R,

and, as in (12)-(13), robot i takes half of each: n . u_i <= (n . (p + c_v q) - R) / (2 c_u) and
n . u_i <= (n . zeta - R) eta / (2 T_c); robot j's rows are the same seen from j (n -> -n). Both have
the normal n, so they are one row with the smaller right-hand side: the QP keeps 2 variables, one
row per relevant neighbour, plus the box, and the same exact solver (and cvxpy) solves it. u = 0
satisfies every row from a safe state (n . (p + c_v q) and n . zeta are points of the current
segment, >= ||c|| >= R). gamma sets how fast h may decay per period, h' >= (1 - gamma T_c) h: a small
gamma keeps the distance, gamma T_c >= 1 allows reaching r_s in one period (then R = r_s and the rows
pass through u = 0, a degenerate cone the solver handles with u = 0 as a candidate).

*Between samples.* Between two samples the pair is never closer than R >= r_s: with
A = n . p - R >= 0, B = n . zeta - R >= 0, D = n . (u_j - u_i), beta(t) = 1 - exp(-a t) (concave) and
c_u(t) = (t - beta(t) / a) / eta (convex), n . p(t) - R = (1 - beta) A + beta B + c_u(t) D. If D >= 0
this is >= min(A, B) >= 0; if D < 0 it is >= the straight line between its values at 0 and T_c
(B >= A) or >= its value at T_c (B < A), both >= 0 by the rows. So the dip below r_s between samples
is 0 in exact arithmetic. What remains is the solver's feasibility tolerance, 1e-9 (1 + |b|) N on a
row, times 2 c_u or 2 T_c / eta per step: with Table 1's robots of the order of 1e-11 m; it grows
with c_u (of the order of 1e-8 m with T_c = 1 s and eta = 1). The tests check the exact solution at
9 interior instants of every period (1e-8 m).

*Which pairs.* At eta = 5 a coasting point moves up to 1.1 m per period, so a pair farther than r_v
can need a row: every pair whose row can bind inside the box (rhs < u_max (|n_x| + |n_y|)) gets one,
whatever its distance. (This assumes robots sense the others within that binding range, which the
physics of a fast swarm implies; the paper's r_v stays the range of f_F.) When u = 0 satisfies all
rows, u_f = t u_nom is feasible for the largest t in [0, 1] the rows and the box allow, so the
optimum obeys ||u* - u_nom|| <= (1 - t) ||u_nom|| = rho, and rows with rhs >= n . u_nom + rho are
slack at u*: they are dropped, exactly (the QP's answer does not change; :func:`screen_radius`).

*Round-off.* The terms n . (p + c_v q) - ||c|| and n . zeta - ||c|| are >= 0 in exact arithmetic
and are clamped at 0 (divided by 2 c_u ~ 1e-7, their 1e-16 m rounding would otherwise become a
negative right-hand side, and two opposed rows an infeasible QP). A pair left on the boundary by the
previous solve (h ~ -1e-13) would still make u = 0 infeasible; within ROUNDOFF_BAND = 1e-6 m below
r_s the row only asks to keep the current distance (R = ||c||). The solvers accept a row violated by
up to FEAS_TOL (1 + |b|) (1e-9 N), which on a row that only keeps a distance would leak about
2 c_u 1e-9 m per step, without end; so every right-hand side is lowered by that tolerance,
b - FEAS_TOL (1 + |b|): the answers satisfy the untightened rows to FEAS_TOL^2, and u = 0 still passes
the solvers' test of every row whose untightened b is >= 0 (no infeasible QP from a safe state).

*Degenerate pairs.* Where the nearest point c is degenerate (||c|| <= 1e-12: a segment through the
origin, e.g. a crossed pair on one line) the normal is the pair's line x_ij / ||x_ij||, and for
coincident robots +x or -x by index order: robot j's normal is always robot i's negated, so the
pair is pushed apart.

*Outside the safe set* (h < -ROUNDOFF_BAND: the pair's coasting segment enters the r_s disc, or a
robot's reaches an obstacle; reported as ``unsafe``). No rate of recovery keeps u = 0 feasible there,
and the fraction gamma T_c of the deficit per period is far slower than the box allows. The row's
normal is the pair's current line n = x_ij / ||x_ij|| (for an obstacle, its outward normal at the
robot), along which braking gains the most distance, and it asks for the larger right-hand side of
(a) both ends of the next segment back at n . y >= r_s within this period and (b) full force along
the line, n . u_i <= -u_max / max(|n_x|, |n_y|): the fastest recovery the box allows, and no more
than is needed once the box can do it in one period. A pair of rows, each feasible in the box, can
still make a QP infeasible (a robot squeezed from two sides): it is solved through the relaxation.
Nothing is guaranteed until the state is back inside the safe set; from there the rows above hold.

*Obstacles.* The same with the robot's own segment [x, z] and a convex obstacle: with s the point of
the segment nearest to the obstacle, d its signed distance and n_out the outward normal there, the
obstacle lies in {y : n_out . (y - s) <= -d}; the rows keep x' and z' in
{y : n_out . (y - s) + d >= R_o}, R_o = r_o + (1 - min(gamma T_c, 1)) (d - r_o), with the whole input
on robot i (no factor 2). The nearest segment point is exact for circles and wall segments and found
by ternary search (the distance to a convex set is convex along a segment) for other obstacles.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from swarm_env.config import SwarmConfig
from swarm_env.core import PairGeometry, pair_geometry
from swarm_env.kernels.cbf import ROUNDOFF_BAND
from swarm_env.kernels.qp import FEAS_TOL

__all__ = ["CONDITIONS", "CBFRows", "cbf_rows", "obstacle_rows", "sampled_obstacle_rows"]

Array = NDArray[np.float64]


@dataclass(frozen=True)
class CBFRows:
    """Halfplanes A u <= b of every robot's QP (15), padded to a common row count M.

    Attributes:
        A: unit row normals (batch, robots, M, 2). b: right-hand sides (batch, robots, M).
        valid: which rows exist (padding rows are invalid: A = 0, b = 1).
        soft: rows that the infeasibility relaxation may violate (the CBF rows); the actuator
            box rows are hard.
        h: the safety function of each CBF row (inf elsewhere), (batch, robots, M).
        n_pairs: how many of the M rows are robot-robot rows (the first ones).
        unsafe: (batch, robots) the robot is outside the safe set: a pair or obstacle with
            h < -ROUNDOFF_BAND, whether or not its row is among the M (a sampled row that cannot
            bind inside the box is not).
    """

    A: Array
    b: Array
    valid: NDArray[np.bool_]
    soft: NDArray[np.bool_]
    h: Array
    n_pairs: int
    unsafe: NDArray[np.bool_]


def obstacle_rows(
    config: SwarmConfig, positions: Array, velocities: Array, gamma: Array, obstacle_distance: float
) -> tuple[Array, Array, Array, NDArray[np.bool_]]:
    """One row per obstacle within sensing range max(d_o, r_v), from its signed distance.

    With r the signed distance to the obstacle (negative inside a solid one) and n_out its outward
    normal, r' = n_out . v, so s = n_out . v and h = r + s T_c - r_o; the row constrains the
    push towards the obstacle, (T_c / m) (-n_out) . u <= L_f h + gamma h. Inside a solid obstacle
    h < 0 and the row demands a push out. One row per obstacle (not only the nearest one) so that a
    robot in a corner, where two walls are equally near, is constrained by both.
    Returns A (batch, robots, n_obstacles, 2), b, h, valid.
    """
    from swarm_env.obstacles import signed_distance

    a = config.eta / config.m
    T_c, m = config.T_c, config.m
    rng = max(config.d_o, config.r_v)
    A_list, b_list, h_list, ok_list = [], [], [], []
    for obs in config.obstacles:
        dist, n_out = signed_distance(obs, positions)
        seen = dist <= rng
        s = (velocities * n_out).sum(-1)
        h = dist + s * T_c - obstacle_distance
        rhs = (m / T_c) * (s - a * T_c * s + gamma[:, None] * h)
        A_list.append(np.where(seen[..., None], -n_out, 0.0))
        b_list.append(np.where(seen, rhs, 1.0))
        h_list.append(h)
        ok_list.append(seen)
    return np.stack(A_list, axis=2), np.stack(b_list, axis=2), np.stack(h_list, axis=2), np.stack(ok_list, axis=2)


CONDITIONS = ("paper", "sampled")

#: Within ROUNDOFF_BAND (m) below the safe distance the sampled condition only asks to keep the
#: current distance: a pair that the previous QP left on the boundary up to round-off (the solver's
#: feasibility tolerance) must not make the next QP infeasible (module docstring, "Round-off").
#: Defined with the fused kernels, which use it too.


def sampled_obstacle_rows(
    config: SwarmConfig,
    positions: Array,
    velocities: Array,
    gamma: Array,
    obstacle_distance: float,
    u_max: float | None = None,
    *,
    numba: bool = True,
) -> tuple[Array, Array, Array, NDArray[np.bool_]]:
    """The sampled-data rows for obstacles (see the module docstring), one per obstacle.

    With s the point of the robot's coasting segment [x, z] nearest to the obstacle, d its signed
    distance and n_out the outward normal there, the obstacle lies in {y : n_out . (y - s) <= -d};
    the row keeps x_{k+1} and z_{k+1} in {y : n_out . (y - s) + d >= R_o},
    R_o = r_o + (1 - min(gamma T_c, 1)) (d - r_o). The whole input is robot i's (no factor 2).
    Returns A (batch, robots, n_obstacles, 2), b, h = d - r_o, and which rows can bind in the box.
    Circles and segments go through a numba kernel (:mod:`swarm_env.kernels.obstacles`, the same bits
    as the numpy lines below, which ``numba=False`` runs).
    """
    from swarm_env.core import zoh_coefficients
    from swarm_env.obstacles import closest_to_segment, kernel_obstacles, signed_distance

    _, c_v, c_u = zoh_coefficients(config.m, config.eta, config.T_c)
    tau, k_z = config.m / config.eta, config.T_c / config.eta
    relax = (1.0 - np.minimum(gamma * config.T_c, 1.0))[:, None]
    packed = kernel_obstacles(config.obstacles) if numba else None
    if packed is not None and positions.ndim == 3 and relax.shape == (positions.shape[0], 1):
        coef = (obstacle_distance, c_v, c_u, tau, k_z, math.inf if u_max is None else float(u_max))
        from swarm_env.kernels.obstacles import sampled_rows

        return sampled_rows(positions, velocities, relax[:, 0], packed, coef, u_max is not None)
    z = positions + tau * velocities
    x_next0 = positions + c_v * velocities  # the next position with u = 0
    A_list, b_list, h_list, ok_list = [], [], [], []
    for obs in config.obstacles:
        near = closest_to_segment(obs, positions, z)
        d, n_out = signed_distance(obs, near)
        h = d - obstacle_distance
        R = np.minimum(obstacle_distance + relax * (d - obstacle_distance), d)
        # n_out . (y - s) >= 0 on the segment (s is its point nearest to the obstacle): clamp the rounding
        ex = np.maximum(np.einsum("...i,...i->...", n_out, x_next0 - near), 0.0)
        ez = np.maximum(np.einsum("...i,...i->...", n_out, z - near), 0.0)
        keep = d - R
        out = h < -ROUNDOFF_BAND
        if out.any():  # outside the safe set: the halfplane of the obstacle at the robot's own position
            d0, n0 = signed_distance(obs, positions)
            n_out = np.where(out[..., None], n0, n_out)
            ex = np.where(out, np.einsum("...i,...i->...", n0, x_next0 - positions) + d0, ex)
            ez = np.where(out, np.einsum("...i,...i->...", n0, z - positions) + d0, ez)
            keep = np.where(out, -obstacle_distance, keep)
        reach = _box_reach(u_max, -n_out)
        rhs = _recovering_rhs(h, keep, ex, ez, c_u, k_z, _box_full(u_max, -n_out))
        A_list.append(-n_out)
        b_list.append(rhs)
        h_list.append(h)
        ok_list.append(rhs < reach)
    return np.stack(A_list, axis=2), np.stack(b_list, axis=2), np.stack(h_list, axis=2), np.stack(ok_list, axis=2)


def _recovering_rhs(h: Array, keep: Array, ex: Array, ez: Array, k_x: float, k_z: float, full: Array) -> Array:
    """A sampled row's right-hand side min((ex + keep) / k_x, (ez + keep) / k_z), lowered by the solver's
    tolerance (:func:`swarm_env.kernels.cbf.tighten`); ``k_x``, ``k_z`` are the input's reach on the
    next position and the coasting point (2 c_u and 2 T_c / eta for a pair's half).

    Inside the safe set up to round-off (h >= -ROUNDOFF_BAND): ex, ez are n . y - ||c|| at the next
    position and coasting point (clamped at 0) and keep = ||c|| - R. Outside it the normal is the
    pair's line (the obstacle's normal at the robot), ex, ez are n . y and keep = -r_s: the row asks to
    be back at r_s along it within this period, or, where the box cannot do that, for the most the
    box can do along the normal (-reach): the fastest recovery the actuator allows. The fused kernels
    compute the same numbers (:func:`swarm_env.kernels.cbf.sampled_row`)."""
    rhs = np.minimum((ex + keep) / k_x, (ez + keep) / k_z)
    rhs = rhs - FEAS_TOL * (1.0 + np.abs(rhs))
    return np.where(h >= -ROUNDOFF_BAND, rhs, np.maximum(rhs, -full))


def _box_full(u_max: float | None, normals: Array) -> Array:
    """n . u of full force along n inside the box, u = u_max n / max(|n_x|, |n_y|): u_max / max(|n_x|, |n_y|)
    (inf without a box in the QP)."""
    if u_max is None:
        return np.full(normals.shape[:-1], np.inf)
    return u_max / np.abs(normals).max(axis=-1)


def _box_reach(u_max: float | None, normals: Array) -> Array:
    """max over the actuator box of n . u: u_max (|n_x| + |n_y|) (inf without a box in the QP)."""
    if u_max is None:
        return np.full(normals.shape[:-1], np.inf)
    return u_max * np.abs(normals).sum(axis=-1)


def _sampled_pair_candidates(config: SwarmConfig, geom: PairGeometry, velocities: Array, gamma: Array, u_max: float | None):
    """Dense (batch, robots, robots) sampled-data pair rows: (n_x, n_y, rhs, h, can_bind)."""
    from swarm_env.core import zoh_coefficients

    _, c_v, c_u = zoh_coefficients(config.m, config.eta, config.T_c)
    tau, k_z = config.m / config.eta, config.T_c / config.eta
    vx, vy = velocities[..., 0], velocities[..., 1]
    px, py = geom.dx, geom.dy
    qx, qy = vx[:, None, :] - vx[:, :, None], vy[:, None, :] - vy[:, :, None]
    dzx, dzy = tau * qx, tau * qy  # zeta - p
    dd = dzx * dzx + dzy * dzy
    t = np.zeros_like(dd)
    np.divide(-(px * dzx + py * dzy), dd, out=t, where=dd > 0)
    t = np.clip(t, 0.0, 1.0)
    cx, cy = px + t * dzx, py + t * dzy
    nc = np.sqrt(cx * cx + cy * cy)
    h = nc - config.r_s
    out = h < -ROUNDOFF_BAND  # outside the safe set: the row's normal is the pair's line
    zero = np.zeros_like(nc)
    nx, ny = _pair_normals(np.where(out, zero, cx), np.where(out, zero, cy), np.where(out, zero, nc), px, py)
    R = config.r_s + (1.0 - np.minimum(gamma * config.T_c, 1.0))[:, None, None] * (nc - config.r_s)
    R = np.minimum(R, nc)  # at the boundary up to round-off: keep the distance
    ax, az = nx * (px + c_v * qx) + ny * (py + c_v * qy), nx * (px + dzx) + ny * (py + dzy)
    # inside: n . y - ||c|| >= 0 for every point y of the segment, clamp its rounding at 0 (else, divided
    # by 2 c_u, a 1e-16 m rounding becomes a negative right-hand side and two opposed rows an infeasible QP)
    ex, ez = np.where(out, ax, np.maximum(ax - nc, 0.0)), np.where(out, az, np.maximum(az - nc, 0.0))
    normals = np.stack([nx, ny], axis=-1)
    reach = _box_reach(u_max, normals)
    rhs = _recovering_rhs(h, np.where(out, -config.r_s, nc - R), ex, ez, 2.0 * c_u, 2.0 * k_z, _box_full(u_max, normals))
    n = geom.dist.shape[1]
    not_self = ~np.eye(n, dtype=bool)[None]
    can_bind = not_self & (rhs < reach)
    return nx, ny, rhs, h, can_bind


def _pair_normals(cx: Array, cy: Array, nc: Array, px: Array, py: Array) -> tuple[Array, Array]:
    """Row normals c / ||c|| of the dense (batch, i, j) pairs; where c is degenerate (||c|| <= 1e-12, a
    segment through the origin) the pair's line x_ij / ||x_ij||, and where the robots coincide too,
    +x for j > i and -x for j < i. Robot j's normal is robot i's negated in every case, so a
    degenerate pair is pushed apart (:func:`swarm_env.kernels.cbf.fallback_normal`, same numbers)."""
    dn = np.sqrt(px * px + py * py)
    safe_nc, safe_dn = np.maximum(nc, 1e-12), np.maximum(dn, 1e-12)
    n = nc.shape[-1]
    order = np.where(np.arange(n)[None, :] > np.arange(n)[:, None], 1.0, -1.0)[None]  # [i, j]: +1 if j > i
    nx = np.where(nc > 1e-12, cx / safe_nc, np.where(dn > 1e-12, px / safe_dn, order))
    ny = np.where(nc > 1e-12, cy / safe_nc, np.where(dn > 1e-12, py / safe_dn, 0.0))
    return nx, ny


def screen_radius(b: Array, nu: Array, valid: NDArray[np.bool_], u_nom: Array, u_max: float | None) -> Array:
    """A radius rho with ||u* - u_nom|| <= rho for the QP optimum u*, when u = 0 is feasible.

    u_f = t u_nom is feasible for the largest t in [0, 1] that the rows (b >= t n . u_nom) and the
    box allow, so rho = (1 - t) ||u_nom|| (with a 1e-9 margin for round-off). Rows with
    b >= n . u_nom + rho are then slack at u*, and dropping them does not change it (the reduced
    QP's optimum obeys the same bound, so it satisfies them too). ``nu`` is n . u_nom per row.
    """
    ratio = np.where(valid & (nu > 0) & (b < nu), np.maximum(b, 0.0) / np.where(nu > 0, nu, 1.0), 1.0)
    t = ratio.min(axis=-1, initial=1.0)
    if u_max is not None:
        big = np.abs(u_nom).max(axis=-1)
        t = np.minimum(t, np.where(big > u_max, u_max / np.maximum(big, 1e-300), 1.0))
    return (1.0 - t) * np.linalg.norm(u_nom, axis=-1) * (1.0 + 1e-9) + 1e-9


def _pair_rows(
    config: SwarmConfig, geom: PairGeometry, velocities: Array, gamma: Array, condition: str, include_box: bool
) -> tuple[int, tuple[Array, Array, Array, NDArray[np.bool_]] | None, NDArray[np.bool_]]:
    """The robot pairs' rows, each robot's k most binding (nearest for the paper's condition) first:
    (k, (A (batch, robots, k, 2), b, h, valid) or None if no robot has one, which robots have a pair
    with h < -ROUNDOFF_BAND (the sampled condition: also among the pairs without a row))."""
    bsz, n = geom.dist.shape[:2]
    unsafe: NDArray[np.bool_] = np.zeros((bsz, n), dtype=bool)
    if condition == "paper":
        cand = geom.neighbours
        key = np.where(cand, geom.dist, np.inf)  # nearest first
    else:
        u_box = config.u_max if include_box else None
        snx, sny, srhs, sh, cand = _sampled_pair_candidates(config, geom, velocities, gamma, u_box)
        key = np.where(cand, srhs, np.inf)  # most binding first
        unsafe = ((sh < -ROUNDOFF_BAND) & ~np.eye(n, dtype=bool)[None]).any(axis=-1)
    k = int(cand.sum(axis=-1).max()) if n > 1 else 0
    if k == 0:
        return 0, None, unsafe
    order = np.argsort(key, axis=-1, kind="stable")[..., :k]
    valid = np.take_along_axis(cand, order, axis=-1)
    if condition == "paper":
        T_c, m, a = config.T_c, config.m, config.eta / config.m
        g = gamma[:, None, None]
        r = np.take_along_axis(geom.dist, order, axis=-1)
        r = np.where(valid, r, 1.0)
        r = np.maximum(r, 1e-12)
        nx = np.take_along_axis(geom.dx, order, axis=-1) / r
        ny = np.take_along_axis(geom.dy, order, axis=-1) / r
        vx, vy = velocities[..., 0], velocities[..., 1]
        qx = np.take_along_axis(np.broadcast_to(vx[:, None, :], (bsz, n, n)), order, axis=-1) - vx[..., None]
        qy = np.take_along_axis(np.broadcast_to(vy[:, None, :], (bsz, n, n)), order, axis=-1) - vy[..., None]
        s = qx * nx + qy * ny
        h = r + s * T_c - config.r_s
        lfh = s + (T_c / r) * (qx * qx + qy * qy - s * s) - a * T_c * s
        rhs = (m / (2.0 * T_c)) * (lfh + g * h)
        unsafe = np.asarray((valid & (h < -ROUNDOFF_BAND)).any(axis=-1))  # every neighbour within r_v has a row
    else:
        nx, ny = np.take_along_axis(snx, order, axis=-1), np.take_along_axis(sny, order, axis=-1)
        rhs = np.take_along_axis(srhs, order, axis=-1)
        h = np.take_along_axis(sh, order, axis=-1)
    return k, (np.stack([nx, ny], axis=-1), rhs, np.where(valid, h, np.inf), valid), unsafe


def _screen_sampled(
    config: SwarmConfig,
    rows_A: list[Array],
    rows_b: list[Array],
    rows_h: list[Array],
    rows_valid: list[NDArray[np.bool_]],
    u_nominal: Array,
    include_box: bool,
) -> None:
    """Exact screening of the sampled condition's rows, in place: when u = 0 satisfies every row (the
    state is safe), the optimum lies within ||u - u_nom|| <= ||u_nom||, so n . u <= n . u_nom + ||u_nom||:
    rows with a larger right-hand side are slack."""
    soft_b = np.concatenate(rows_b, axis=2)
    soft_A = np.concatenate(rows_A, axis=2)
    soft_ok = np.concatenate(rows_valid, axis=2)
    zero_ok = np.all(~soft_ok | (soft_b >= -FEAS_TOL * (1.0 + np.abs(soft_b))), axis=-1, keepdims=True)  # the solvers' test
    u_nom = np.asarray(u_nominal)
    nu = np.einsum("bnmk,bnk->bnm", soft_A, u_nom)
    reach = nu + screen_radius(soft_b, nu, soft_ok, u_nom, config.u_max if include_box else None)[..., None]
    keep = ~zero_ok | (soft_b < reach)
    start = 0
    for idx, block in enumerate(rows_valid):
        w = block.shape[-1]
        rows_valid[idx] = block & keep[..., start : start + w]
        rows_h[idx] = np.where(rows_valid[idx], rows_h[idx], np.inf)
        start += w


def cbf_rows(
    config: SwarmConfig,
    positions: Array,
    velocities: Array,
    gamma: Array,
    *,
    obstacle_distance: float,
    include_box: bool = True,
    geometry: PairGeometry | None = None,
    condition: str = "paper",
    u_nominal: Array | None = None,
) -> CBFRows:
    """Build the constraints of QP (15) for all robots. ``gamma`` has shape (batch,).

    ``condition``: ``"paper"`` (eq. 12 for the neighbours within r_v) or ``"sampled"`` (the
    sampled-data condition of the module docstring, for every pair whose row can bind; ``u_nominal``
    is then needed to screen the rows exactly). ``geometry``: the pair geometry of ``positions`` if
    the caller already has it (the core caches it).
    """
    if condition not in CONDITIONS:
        raise ValueError(f"condition must be one of {CONDITIONS}, got {condition!r}")
    if condition == "sampled" and u_nominal is None:
        raise ValueError("condition='sampled' needs u_nominal (to screen the rows that can bind)")
    bsz, n, _ = positions.shape
    geom = pair_geometry(positions, config.r_v) if geometry is None else geometry
    k, pair_block, unsafe = _pair_rows(config, geom, velocities, gamma, condition, include_box)
    rows_A: list[Array] = []
    rows_b: list[Array] = []
    rows_h: list[Array] = []
    rows_valid: list[NDArray[np.bool_]] = []
    if pair_block is not None:
        rows_A.append(pair_block[0])
        rows_b.append(pair_block[1])
        rows_h.append(pair_block[2])
        rows_valid.append(pair_block[3])

    if config.obstacles:
        if condition == "paper":
            A_o, b_o, h_o, ok_o = obstacle_rows(config, positions, velocities, gamma, obstacle_distance)
        else:
            u_box = config.u_max if include_box else None
            A_o, b_o, h_o, ok_o = sampled_obstacle_rows(config, positions, velocities, gamma, obstacle_distance, u_box)
        rows_A.append(A_o)
        rows_b.append(b_o)
        rows_h.append(np.where(ok_o, h_o, np.inf))
        rows_valid.append(ok_o)
        out_o = h_o < -ROUNDOFF_BAND  # the paper's: within range; the sampled's: also rows that cannot bind
        unsafe = unsafe | (out_o & ok_o if condition == "paper" else out_o).any(axis=-1)

    n_soft = sum(x.shape[-1] for x in rows_b)
    if u_nominal is not None and condition == "sampled" and n_soft:
        _screen_sampled(config, rows_A, rows_b, rows_h, rows_valid, u_nominal, include_box)
    if include_box and config.u_max is not None:
        box = np.array([[1.0, 0.0], [-1.0, 0.0], [0.0, 1.0], [0.0, -1.0]])
        rows_A.append(np.broadcast_to(box, (bsz, n, 4, 2)))
        rows_b.append(np.full((bsz, n, 4), float(config.u_max)))
        rows_h.append(np.full((bsz, n, 4), np.inf))
        rows_valid.append(np.ones((bsz, n, 4), dtype=bool))

    if not rows_A:
        empty = np.zeros((bsz, n, 0))
        return CBFRows(np.zeros((bsz, n, 0, 2)), empty, empty.astype(bool), empty.astype(bool), empty, 0, unsafe)
    A = np.concatenate(rows_A, axis=2)
    b = np.concatenate(rows_b, axis=2)
    valid = np.concatenate(rows_valid, axis=2)
    A = np.where(valid[..., None], A, 0.0)
    b = np.where(valid, b, 1.0)
    soft = np.zeros(valid.shape, dtype=bool)
    soft[..., :n_soft] = True
    soft &= valid
    return CBFRows(A=A, b=b, valid=valid, soft=soft, h=np.concatenate(rows_h, axis=2), n_pairs=k, unsafe=unsafe)
