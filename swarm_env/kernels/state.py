"""Kernels of the core's per-robot work: the swarms' extents, the exact zero-order-hold step and
the periodic field's unit gradient, each one pass without (batch, robots, 2) temporaries and with the
bits of its numpy counterpart (:func:`swarm_env.core.zoh_step`, numpy's max and min, and
:meth:`swarm_env.fields.PeriodicField.unit_gradient`'s numpy path)."""

from __future__ import annotations

import functools
import math
from typing import Any

from swarm_env.kernels import jit

__all__ = ["direction_kernels", "extent_kernels", "zoh_kernels"]

prange = range  # numba.prange once compiled


def _extent_loop(pos, out):  # pragma: no cover - compiled by numba
    for b in prange(pos.shape[0]):
        lo0 = hi0 = pos[b, 0, 0]
        lo1 = hi1 = pos[b, 0, 1]
        for i in range(1, pos.shape[1]):
            x, y = pos[b, i, 0], pos[b, i, 1]
            lo0, hi0 = min(lo0, x), max(hi0, x)
            lo1, hi1 = min(lo1, y), max(hi1, y)
        out[b, 0] = hi0 - lo0
        out[b, 1] = hi1 - lo1


def _zoh_loop(pos, vel, u, umax, alpha, c_v, c_u, c_w, new_pos, new_vel, u_out):  # pragma: no cover - numba
    """Clip to the box and take the exact ZOH step in one pass; returns the number of non-finite inputs
    (the caller refuses the step then). The same operations, in the same order, as
    :func:`swarm_env.core.zoh_step` after ``np.clip``: the same bits."""
    B, N = pos.shape[0], pos.shape[1]
    bad = 0
    for b in prange(B):
        for i in range(N):
            for ax in range(2):
                w = u[b, i, ax]
                if not math.isfinite(w):
                    bad += 1
                w = min(max(w, -umax), umax)
                v = vel[b, i, ax]
                u_out[b, i, ax] = w
                new_pos[b, i, ax] = pos[b, i, ax] + c_v * v + c_u * w
                new_vel[b, i, ax] = alpha * v + c_w * w
    return bad


def _periodic_dir_loop(pos, axis, amplitude, wavelength, period, phase, t, out):  # pragma: no cover - numba
    """Unit gradient of the periodic field: g = (-A k) sin(k x) sin(2 pi t / T_f + phase) on ``axis``
    with k = 2 pi / lambda, g / sqrt(g g) where sqrt(g g) > 1e-300, else 0 (the operations of
    :meth:`swarm_env.fields.PeriodicField.unit_gradient`, in its order). A parameter holds one value
    per swarm or one for all (index b % its length).

    Most robots skip the sine of their position. In binary floating point sqrt(fl(g g)) = |g| when
    g g neither underflows nor overflows, so the answer is g / |g| = +-1 exactly: the sign of g. The
    sign of sin(y), y = k x, is (-1)^q sign(r) with q = round(y / pi) and r = y - q pi, |r| <= pi / 2;
    r computed in floating point is off by less than 1e-15 (1 + |y|), so where |r| > 1e-9 (1 + |y|)
    that sign is certain, and libm's sine (error < 1 ulp) has it too, being at least 6e-10 in size.
    The per-swarm bound on |A k tf| keeps g g normal there. Every other robot (near a zero of the
    field, or |y| >= 1e6, or a swarm whose bound fails) takes the sine: the same bits either way
    (tested against the numpy path). The sine is most of this kernel's cost, hence the shortcut."""
    B, N = pos.shape[0], pos.shape[1]
    other = 1 - axis
    inv_pi = 1.0 / math.pi
    for b in prange(B):
        k = 2.0 * math.pi / wavelength[b % wavelength.shape[0]]
        minus_a_k = -amplitude[b % amplitude.shape[0]] * k
        tf = math.sin(2.0 * math.pi * t[b] / period[b % period.shape[0]] + phase[b % phase.shape[0]])
        scale = abs(minus_a_k) * abs(tf)
        # with |sin| in [6e-10, 1]: |g| in [6e-140, 1e130], so g g is a normal number
        sure = 1e-130 < scale < 1e130
        s0 = 1.0 if (minus_a_k > 0.0) == (tf > 0.0) else -1.0
        for i in range(N):
            out[b, i, other] = 0.0
            y = k * pos[b, i, axis]
            if sure and abs(y) < 1e6:
                q = math.floor(y * inv_pi + 0.5)
                r = y - q * math.pi
                if abs(r) > 1e-9 * (1.0 + abs(y)):
                    odd = q - 2.0 * math.floor(0.5 * q) != 0.0
                    out[b, i, axis] = s0 if (r > 0.0) != odd else -s0
                    continue
            g = minus_a_k * math.sin(y) * tf
            norm = math.sqrt(g * g)
            out[b, i, axis] = g / norm if norm > 1e-300 else 0.0


@functools.cache
def extent_kernels() -> tuple[Any, Any]:
    """(parallel, serial) builds of the extent loop."""
    jit.bind_prange(globals())
    return jit.jit_variants(_extent_loop)


@functools.cache
def zoh_kernels() -> tuple[Any, Any]:
    """(parallel, serial) builds of the clipped zero-order-hold step."""
    jit.bind_prange(globals())
    return jit.jit_variants(_zoh_loop)


@functools.cache
def direction_kernels() -> tuple[Any, Any]:
    """(parallel, serial) builds of the periodic field's unit gradient."""
    jit.bind_prange(globals())
    return jit.jit_variants(_periodic_dir_loop)
