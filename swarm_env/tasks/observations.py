"""The local observation every built-in task gives each robot: what it senses of itself, its K
nearest neighbours within r_v and the nearest obstacle (batched over swarms and robots)."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from swarm_env.base_model import nearest_obstacles
from swarm_env.config import SwarmConfig
from swarm_env.core import SwarmCore

__all__ = ["local_observations", "obs_bounds", "obs_dim", "obs_labels", "obstacle_sensing_range"]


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
    the nearest obstacle point relative to the robot (2, clipped to the sensing range) and a mask
    (1), zero beyond the sensing range max(d_o, r_v) (inside a solid obstacle the mask is 1).
    """
    cfg = core.config
    b, n = core.batch_size, core.n_robots
    k = cfg.n_neighbors
    out = np.zeros((b, n, obs_dim(cfg)), dtype=np.float32)
    out[..., 0:2] = core.velocities
    out[..., 2:4] = core.field_direction()

    kk = min(k, n - 1)
    if core.use_numba:
        block = _nearest_sparse_numba(core, kk) if core.sparse else _nearest_dense_numba(core, kk)
    else:
        block = _nearest_sparse(core, kk) if core.sparse else _nearest_dense(core, kk)
    out[..., 4 : 4 + 5 * kk] = block.reshape(b, n, 5 * kk)

    if cfg.obstacles:
        points, dist, _ = nearest_obstacles(core)
        seen = dist <= obstacle_sensing_range(cfg)
        o = obstacle_sensing_range(cfg)  # deep inside a large disc the rim can be farther: keep within bounds
        rel = np.where(seen[..., None], np.clip(points - core.positions, -o, o), 0.0)
        out[..., -3:-1] = rel
        out[..., -1] = seen
    return out


def _nearest_dense_numba(core: SwarmCore, kk: int) -> NDArray[np.float64]:
    """:func:`_nearest_dense` by a partial selection per robot (the same bits, see
    :mod:`swarm_env.kernels.neighbourhood`)."""
    from swarm_env.kernels import jit
    from swarm_env.kernels.neighbourhood import dense_block_kernels

    geom = core.geometry
    block = np.zeros((core.batch_size, core.n_robots, kk, 5))
    kernel = jit.pick(dense_block_kernels(), core.batch_size * core.n_robots)
    kernel(geom.dist, geom.dx, geom.dy, np.ascontiguousarray(core.velocities), float(core.config.r_v), block)
    return block


def _nearest_sparse_numba(core: SwarmCore, kk: int) -> NDArray[np.float64]:
    """:func:`_nearest_sparse` by a partial selection per robot over the neighbour list (the same bits)."""
    from swarm_env.kernels import jit
    from swarm_env.kernels.neighbourhood import sparse_block_kernels
    from swarm_env.neighbours import edges

    b, n = core.batch_size, core.n_robots
    e = edges(core)
    block = np.zeros((b * n, kk, 5))
    kernel = jit.pick(sparse_block_kernels(), b * n)
    vel = np.ascontiguousarray(core.velocities).reshape(b * n, 2)
    kernel(core.neighbours.ptr, e.dst, e.dx, e.dy, e.dist, vel, float(core.config.r_v), block)
    return block.reshape(b, n, kk, 5)


def _nearest_dense(core: SwarmCore, kk: int) -> NDArray[np.float64]:
    """(batch, robots, kk, 5) neighbour block from the dense pair geometry: a full sort per robot."""
    geom = core.geometry
    b, n = core.batch_size, core.n_robots
    order = np.argsort(geom.dist, axis=-1, kind="stable")[..., :kk]  # (b, n, kk), self (inf) sorts last
    d = np.take_along_axis(geom.dist, order, axis=-1)
    mask = d <= core.config.r_v
    vel_j = np.take_along_axis(core.velocities[:, None, :, :], order[..., None], axis=2)  # (b, n, kk, 2)
    block = np.zeros((b, n, kk, 5))
    block[..., 0] = np.take_along_axis(geom.dx, order, axis=-1)
    block[..., 1] = np.take_along_axis(geom.dy, order, axis=-1)
    block[..., 2:4] = vel_j - core.velocities[:, :, None, :]
    block[..., 4] = 1.0
    block[~mask] = 0.0
    return block


def _nearest_sparse(core: SwarmCore, kk: int) -> NDArray[np.float64]:
    """The same block from the neighbour list (O(pairs), no (batch, robots, robots) array): per robot
    its listed neighbours sorted by (distance, index), the first kk within r_v. The distances use the
    dense geometry's formula and the ties its stable order, so the block is the same to the bit."""
    from swarm_env.neighbours import edges

    nb = core.neighbours
    b, n = core.batch_size, core.n_robots
    vel = core.velocities.reshape(b * n, 2)
    e_all = edges(core)
    src, dst, dx, dy, dist = e_all.src, e_all.dst, e_all.dx, e_all.dy, e_all.dist
    keep = dist <= core.config.r_v
    order = np.lexsort((nb.nbr[keep], dist[keep], src[keep]))  # by robot, then distance, then index
    src_k = src[keep][order]
    start = np.zeros(b * n + 1, dtype=np.int64)
    np.cumsum(np.bincount(src_k, minlength=b * n), out=start[1:])
    rank = np.arange(len(src_k)) - start[src_k]
    sel = rank < kk
    e = np.flatnonzero(keep)[order][sel]
    block = np.zeros((b * n, kk, 5))
    slot = (src_k[sel], rank[sel])
    block[slot + (0,)] = dx[e]
    block[slot + (1,)] = dy[e]
    block[slot + (2,)] = vel[dst[e], 0] - vel[src[e], 0]
    block[slot + (3,)] = vel[dst[e], 1] - vel[src[e], 1]
    block[slot + (4,)] = 1.0
    return block.reshape(b, n, kk, 5)
