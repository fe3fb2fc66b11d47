"""Local observations and task rewards, batched over swarms and robots.

Both are pure functions of a :class:`~swarm_env.core.SwarmCore`, shared by the PettingZoo env,
the Gymnasium env and vector envs.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from swarm_env.config import SwarmConfig
from swarm_env.core import SwarmCore
from swarm_env.fields import unit_gradient
from swarm_env.obstacles import nearest_obstacle_points

__all__ = ["local_observations", "obs_bounds", "obs_dim", "obs_labels", "step_with_rewards", "task_rewards"]

Array = NDArray[np.float64]


def obs_dim(config: SwarmConfig) -> int:
    """Length of one robot's observation vector: 4 + 5 K + 3."""
    return 4 + 5 * config.n_neighbors + 3


def obs_labels(config: SwarmConfig) -> list[str]:
    """A name for every entry of the observation vector, in order."""
    labels = ["vx", "vy", "field_dir_x", "field_dir_y"]
    for k in range(config.n_neighbors):
        labels += [f"nb{k}_dx", f"nb{k}_dy", f"nb{k}_dvx", f"nb{k}_dvy", f"nb{k}_mask"]
    return labels + ["obstacle_dx", "obstacle_dy", "obstacle_mask"]


def obstacle_sensing_range(config: SwarmConfig) -> float:
    """Robots sense the nearest obstacle point within max(d_o, r_v)."""
    return max(config.d_o, config.r_v)


def obs_bounds(config: SwarmConfig) -> tuple[NDArray[np.float32], NDArray[np.float32]]:
    """Low and high bounds of one robot's observation.

    With an actuator bound, |v| <= u_max / eta on each axis once the robots start at rest (the
    zero-order-hold update is a convex combination of v and u / eta), so velocities have finite
    bounds (with 1 % margin); unbounded actuators give infinite velocity bounds.
    """
    v = np.inf if config.u_max is None else 1.01 * config.u_max / config.eta
    r = config.r_v
    o = obstacle_sensing_range(config)
    high = [v, v, 1.0, 1.0] if config.normalize_gradient else [v, v, np.inf, np.inf]
    low = [-v, -v, -high[2], -high[3]]
    for _ in range(config.n_neighbors):
        high += [r, r, 2 * v, 2 * v, 1.0]
        low += [-r, -r, -2 * v, -2 * v, 0.0]
    high += [o, o, 1.0]
    low += [-o, -o, 0.0]
    return np.array(low, dtype=np.float32), np.array(high, dtype=np.float32)


def local_observations(core: SwarmCore) -> NDArray[np.float32]:
    """Observations of every robot of every swarm, (batch, robots, obs_dim), float32.

    Layout per robot (see :func:`obs_labels`): own velocity (2); the field direction
    grad c / ||grad c|| at the robot (2; the raw gradient if ``normalize_gradient`` is False);
    for the K nearest neighbours within r_v, nearest first: relative position x_j - x_i (2),
    relative velocity v_j - v_i (2), mask 1 (0 for an empty slot, whose other entries are 0);
    the nearest obstacle point relative to the robot (2) and a mask (1), zero beyond the
    sensing range max(d_o, r_v).
    """
    cfg = core.config
    b, n = core.batch_size, core.n_robots
    k = cfg.n_neighbors
    geom = core.geometry
    out = np.zeros((b, n, obs_dim(cfg)), dtype=np.float32)
    out[..., 0:2] = core.velocities
    out[..., 2:4] = unit_gradient(core.field, core.positions, core.time, cfg.normalize_gradient)

    kk = min(k, n - 1)
    order = np.argsort(geom.dist, axis=-1, kind="stable")[..., :kk]  # (b, n, kk), self (inf) sorts last
    d = np.take_along_axis(geom.dist, order, axis=-1)
    mask = d <= cfg.r_v
    vel_j = np.take_along_axis(core.velocities[:, None, :, :], order[..., None], axis=2)  # (b, n, kk, 2)
    block = np.zeros((b, n, kk, 5))
    block[..., 0] = np.take_along_axis(geom.dx, order, axis=-1)
    block[..., 1] = np.take_along_axis(geom.dy, order, axis=-1)
    block[..., 2:4] = vel_j - core.velocities[:, :, None, :]
    block[..., 4] = 1.0
    block[~mask] = 0.0
    out[..., 4 : 4 + 5 * kk] = block.reshape(b, n, 5 * kk)

    if cfg.obstacles:
        points, dist = nearest_obstacle_points(cfg.obstacles, core.positions)
        seen = dist <= obstacle_sensing_range(cfg)
        rel = np.where(seen[..., None], points - core.positions, 0.0)
        out[..., -3:-1] = rel
        out[..., -1] = seen
    return out


def task_rewards(core: SwarmCore, prev_positions: Array, u: Array, direction: Array) -> Array:
    """Per-robot task reward (batch, robots), from :class:`~swarm_env.config.RewardWeights` w:

    r_i = w.progress  * (x_i' - x_i) . e_i / T_c            (velocity along the field direction e_i,
                                                              taken before the step)
        - w.cohesion  * mean_{j in N_i} (||x_ij|| - r_c)^2   (or 1 if robot i has no neighbour)
        - w.collision * #{j : ||x_ij|| < r_s}
        - w.control   * (||u_i|| / u_scale)^2                  (u_scale = u_max, or k_F if unbounded)
    """
    cfg = core.config
    w = cfg.reward
    geom = core.geometry
    r = np.zeros(core.positions.shape[:2])
    if w.progress:
        r += w.progress * np.einsum("bni,bni->bn", core.positions - prev_positions, direction) / cfg.T_c
    if w.cohesion:
        nb = geom.neighbours
        count = nb.sum(axis=-1)
        dev = np.where(nb, (np.where(nb, geom.dist, cfg.r_c) - cfg.r_c) ** 2, 0.0).sum(axis=-1)
        r -= w.cohesion * np.where(count > 0, dev / np.maximum(count, 1), 1.0)
    if w.collision:
        r -= w.collision * (geom.dist < cfg.r_s).sum(axis=-1)
    if w.control:
        scale = cfg.u_max if cfg.u_max is not None else cfg.k_F
        r -= w.control * np.einsum("bni,bni->bn", u, u) / scale**2
    return r


def step_with_rewards(core: SwarmCore, u: Array) -> tuple[Array, Array]:
    """Step every swarm with input ``u`` and score it: ``(applied input, rewards (batch, robots))``.

    The progress term needs the field direction at the state the input was chosen in, so stepping
    and scoring are one function that every front end calls.
    """
    prev = core.positions.copy()
    direction = unit_gradient(core.field, core.positions, core.time, core.config.normalize_gradient)
    applied = core.step(u)
    return applied, task_rewards(core, prev, applied, direction)
