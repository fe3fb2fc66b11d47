"""Hand-written policies: the paper's base model, uniform random actions, full action along the field,
and a convoy that pushes along the field while keeping its neighbours.

Two shapes of policy live in the package:

* a **per-agent policy** for the PettingZoo env: ``policy(observations, infos) -> {agent: action}``
  (:class:`BaseModelPolicy`);
* a **batched policy** for the pipeline, the sweep and the evaluation: ``policy(obs) -> actions``
  with ``obs`` (swarms, robots, obs_dim) float32 and actions (swarms, robots, 2) in the envs'
  action convention (force = action_scale * action; one policy shared by all robots, as in RL
  training). Trained policies (:mod:`swarm_env.policies.sb3`) and :class:`RandomPolicy` are batched.
"""

from __future__ import annotations

import inspect
import math
import numbers
from typing import Any

import numpy as np
from numpy.typing import NDArray

__all__ = ["BaseModelPolicy", "ConvoyPolicy", "FieldPolicy", "RandomPolicy"]


class BaseModelPolicy:
    """The paper's base model (eq. 2) as a policy for the parallel env.

    Maps ``(observations, infos)`` to ``{agent: infos[agent]["reference_action"]}``, the base model's
    input (in action units) at the state the observations were taken in. The actions stay float64,
    so the env reproduces the paper's controller exactly (a float32 cast would round the forces).

    >>> import swarm_env
    >>> env = swarm_env.parallel_env(n_robots=4)
    >>> policy = swarm_env.BaseModelPolicy()
    >>> obs, infos = env.reset(seed=1)
    >>> obs, rew, term, trunc, infos = env.step(policy(obs, infos))
    """

    def __call__(self, observations: dict[str, Any], infos: dict[str, dict[str, Any]]) -> dict[str, NDArray[np.float64]]:
        missing = [a for a in observations if "reference_action" not in infos.get(a, {})]
        if missing:
            raise KeyError(f"infos lack 'reference_action' for agents {missing[:5]}: pass the infos the env returned")
        return {a: np.asarray(infos[a]["reference_action"], dtype=np.float64) for a in observations}


class RandomPolicy:
    """Uniform random actions in [-1, 1] per component, from its own seeded generator (batched).

    ``seed`` is anything :func:`numpy.random.default_rng` takes; :meth:`reset` restarts the stream,
    so every rollout that resets it draws the same actions.

    >>> import numpy as np
    >>> policy = RandomPolicy(seed=0)
    >>> policy(np.zeros((3, 4, 47), np.float32)).shape
    (3, 4, 2)
    """

    def __init__(self, seed: Any = None) -> None:
        self.seed = seed
        self.reset()

    def reset(self) -> None:
        """Restart the generator from ``seed``."""
        self.rng = np.random.default_rng(self.seed)

    def __call__(self, obs: NDArray[np.float32]) -> NDArray[np.float64]:
        b, n = np.shape(obs)[:2]
        return self.rng.uniform(-1.0, 1.0, size=(b, n, 2))

    def __repr__(self) -> str:
        return f"RandomPolicy(seed={self.seed!r})"


class FieldPolicy:
    """One action unit along the observed field direction (observation entries 2, 3), batched: a
    hand-written baseline beside the learned policies. ``residual=True`` adds it to the base model
    (``"field+base"`` in the evaluation).

    >>> import numpy as np
    >>> obs = np.zeros((1, 2, 47), np.float32); obs[..., 2] = 1.0
    >>> FieldPolicy()(obs)[0, 0].tolist()
    [1.0, 0.0]
    """

    def __init__(self, residual: bool = False) -> None:
        self.residual = bool(residual)

    def __call__(self, obs: NDArray[np.float32]) -> NDArray[np.float64]:
        return np.asarray(obs[..., 2:4], dtype=np.float64)

    def __repr__(self) -> str:
        return f"FieldPolicy(residual={self.residual})"


def _neighbour_width(width: int) -> int:
    """K of an observation row of ``width`` entries: 4 + 5 K + 3, then 3 control entries, 3 situation
    entries, both or neither (the extras 7, 10, 13 differ mod 5, so K is unique)."""
    for extra in (7, 10, 13):
        if width >= extra + 5 and (width - extra) % 5 == 0:
            return (width - extra) // 5
    raise ValueError(
        f"observations must have 4 + 5 K + 3 (+ 3 control) (+ 3 situation) entries per robot (the task layout), got {width}"
    )


def _off_near_wall(u: NDArray[np.float64], normal: NDArray[np.float64], near: NDArray[np.bool_]) -> NDArray[np.float64]:
    """``u`` without its part towards the obstacle point of ``normal`` where ``near`` (the filter would cancel it)."""
    into = np.maximum(np.einsum("...d,...d->...", u, normal), 0.0)
    return u - np.where(near[..., None], into[..., None] * normal, 0.0)


class ConvoyPolicy:
    """One action unit along the field, gated so that the swarm moves as a convoy (batched; a
    hand-written baseline, and the controller the default training corrects). ``residual=True`` adds
    it to the base model (``"convoy+base"`` in the evaluation).

    Each robot, from its own observation only (the task layout: field direction, the K nearest
    neighbours within r_v, the nearest obstacle point):

    * **slides along a wall**: when the nearest obstacle point is closer than ``wall`` and the field
      points into it, the push is one unit along the obstacle, in the direction of the field's
      component along it (the filter would cancel the rest);
    * **keeps its distance to the robot ahead**: the push is scaled by
      clip((d - ``ahead_stop``) / (``ahead_free`` - ``ahead_stop``), 0, 1) for the nearest neighbour
      within 60 degrees of the field direction (d its distance), so it does not press into a queue
      (the filter's rows would stop it);
    * **waits for the robot behind**: the push is scaled by
      clip((``wait_stop`` - d) / (``wait_stop`` - ``wait_full``), 0, 1) for the nearest neighbour more
      than 107 degrees from the field direction (cos < -0.3), so the first robots through an opening
      do not run away from the ones still queueing (r_v = 1.5 m in the paper's cases: a follower
      beyond it is lost from sight and the swarm is torn);
    * **rejoins the swarm**: when even its nearest neighbour is farther than ``rejoin_start``, the
      action turns towards the centroid of the neighbours it sees, wholly at ``rejoin_full``
      (u = (1 - w) u_gated + w c / ||c||, w = clip((d_min - ``rejoin_start``) / (``rejoin_full`` -
      ``rejoin_start``), 0, 1)), so a robot squeezed out at the swarm's edge comes back before it
      loses sight of the others (without the part towards a wall within ``wall``). A robot that
      sees no neighbour keeps the gated push.
      ``rejoin_start=None`` turns it off (the convoy of the runs saved before it existed);
    * **backs off**: when the nearest neighbour ahead is closer than ``ahead_stop``, the action gains
      ``backoff`` action units away from it times clip((``ahead_stop`` - d) / (``ahead_stop`` -
      ``backoff_full``), 0, 1) (again without the part towards a wall within ``wall``; the sum is
      cut to one unit), so that a robot the queue has pressed against the next one makes room: a
      robot wedged between a wall end and the one behind it cannot move otherwise (each of the
      two filters stops its robot from closing on the other). ``backoff=None`` turns it off (the
      convoy of the runs saved before it existed);
    * **keeps clear of every near neighbour**: last, for each neighbour seen closer than
      ``clear_free``, the action loses its part towards that neighbour (none if it points away) times
      w = clip((``clear_free`` - d) / (``clear_free`` - ``clear_stop``), 0, 1) per sweep; two sweeps
      over the neighbour slots in their order (nearest first in the tasks' layout): relaxed cyclic
      projections onto the half-planes that do not close on them. A lone neighbour keeps
      1 - (1 - w)^2 of that part away, all of it from ``clear_stop`` on; since ``clear_free`` (1.1 m)
      is beyond ``ahead_free`` (1 m), a robot straight ahead slows the push from 1.1 m (a quarter of
      it left at 1 m). Between neighbours on opposite sides two sweeps do not converge, and the part
      towards one can even grow (the filter holds it). The ahead gate sees only 60 degrees either
      side of the field: this also stops the push into a robot beside or diagonally ahead (the
      filter's rows would cancel it), and a robot held by one ahead slides round it, so that behind
      the wall the swarm gathers several robots wide instead of in a two-robot column from the
      source back to the opening. What is left may point into a near wall: the filter turns it into
      a slide along the wall, and cutting that part too held the robots there (in a trial on the
      gap task, success at gamma 5 fell from 0.87 to 0.73). ``clear_stop=None`` turns it off (the
      convoy of the runs saved before it existed).

    The distances default to the paper's robots (r_s 0.8 m, r_c 1 m, r_v 1.5 m). The field entries are
    taken as a unit direction (the tasks' default, ``normalize_gradient``); with a raw gradient the
    push scales with it and the angle tests are off.

    >>> import numpy as np
    >>> obs = np.zeros((1, 1, 47), np.float32); obs[..., 2] = 1.0   # a robot alone: the full push
    >>> ConvoyPolicy()(obs)[0, 0].tolist()
    [1.0, 0.0]
    >>> obs[0, 0, 4:9] = [0.95, 0.0, 0.0, 0.0, 1.0]   # a neighbour 0.95 m ahead: the ahead gate halves it,
    >>> ConvoyPolicy(clear_stop=None, clear_free=None)(obs)[0, 0].round(6).tolist()
    [0.5, 0.0]
    >>> ConvoyPolicy()(obs)[0, 0].round(6).tolist()   # and each sweep of keeping clear leaves a quarter
    [0.03125, 0.0]
    """

    def __init__(
        self,
        residual: bool = False,
        ahead_stop: float = 0.9,
        ahead_free: float = 1.0,
        wait_full: float = 1.2,
        wait_stop: float = 1.35,
        wall: float = 1.0,
        rejoin_start: float | None = 1.15,
        rejoin_full: float | None = 1.35,
        backoff: float | None = 0.5,
        backoff_full: float | None = 0.8,
        clear_stop: float | None = 0.9,
        clear_free: float | None = 1.1,
    ) -> None:
        values = {"ahead_stop": ahead_stop, "ahead_free": ahead_free, "wait_full": wait_full, "wait_stop": wait_stop,
                     "wall": wall, "rejoin_start": rejoin_start, "rejoin_full": rejoin_full, "backoff_full": backoff_full,
                     "backoff": backoff, "clear_stop": clear_stop, "clear_free": clear_free}  # fmt: skip
        for key, value in values.items():
            if value is None and key.startswith(("rejoin", "backoff", "clear")):
                continue
            if isinstance(value, bool) or not isinstance(value, numbers.Real) or not math.isfinite(value):
                unit = "action units" if key == "backoff" else "metres"
                raise TypeError(f"{key} must be a finite number of {unit}, got {value!r}")
        if not 0 < ahead_stop < ahead_free:
            raise ValueError(f"need 0 < ahead_stop < ahead_free (m), got ahead_stop={ahead_stop!r}, ahead_free={ahead_free!r}")
        if not 0 < wait_full < wait_stop:
            raise ValueError(f"need 0 < wait_full < wait_stop (m), got wait_full={wait_full!r}, wait_stop={wait_stop!r}")
        if not wall > 0:
            raise ValueError(f"wall must be > 0 (m), got {wall!r}")
        if (rejoin_start is None) != (rejoin_full is None) or (
            rejoin_start is not None and rejoin_full is not None and not 0 < rejoin_start < rejoin_full
        ):
            raise ValueError(
                f"need 0 < rejoin_start < rejoin_full (m), or both None (no rejoining), "
                f"got rejoin_start={rejoin_start!r}, rejoin_full={rejoin_full!r}"
            )
        if (backoff is None) != (backoff_full is None):
            raise ValueError(
                f"backoff and backoff_full are set together, or both None (no backing off), "
                f"got backoff={backoff!r}, backoff_full={backoff_full!r}"
            )
        if backoff is not None and backoff_full is not None:
            if not 0 <= backoff <= 1:
                raise ValueError(f"backoff must be in [0, 1] (action units), got {backoff!r}")
            if not 0 < backoff_full < ahead_stop:
                raise ValueError(
                    f"backoff_full must be in (0, ahead_stop) = (0, {ahead_stop!r}) m while the back-off is on, got "
                    f"{backoff_full!r}: pass a smaller backoff_full, or backoff=None, backoff_full=None"
                )
        if (clear_stop is None) != (clear_free is None) or (
            clear_stop is not None and clear_free is not None and not 0 < clear_stop < clear_free
        ):
            raise ValueError(
                f"need 0 < clear_stop < clear_free (m), or both None (no keeping clear), "
                f"got clear_stop={clear_stop!r}, clear_free={clear_free!r}"
            )
        self.residual = bool(residual)
        self.ahead_stop, self.ahead_free = float(ahead_stop), float(ahead_free)
        self.wait_full, self.wait_stop, self.wall = float(wait_full), float(wait_stop), float(wall)
        self.rejoin_start = None if rejoin_start is None else float(rejoin_start)
        self.rejoin_full = None if rejoin_full is None else float(rejoin_full)
        self.backoff = None if backoff is None else float(backoff)
        self.backoff_full = None if backoff_full is None else float(backoff_full)
        self.clear_stop = None if clear_stop is None else float(clear_stop)
        self.clear_free = None if clear_free is None else float(clear_free)

    def __call__(self, obs: NDArray[np.float32]) -> NDArray[np.float64]:
        o = np.asarray(obs, dtype=np.float64)
        k = _neighbour_width(o.shape[-1])
        f = o[..., 2:4]  # the field direction: a unit vector unless the config turns normalize_gradient off
        nb = o[..., 4 : 4 + 5 * k].reshape(*o.shape[:-1], k, 5)
        rel, seen = nb[..., 0:2], nb[..., 4] > 0.5
        dist = np.linalg.norm(rel, axis=-1)
        cos = np.einsum("...kd,...d->...k", rel, f) / np.maximum(dist, 1e-12)
        push = f
        point, sensed = o[..., 4 + 5 * k : 6 + 5 * k], o[..., 6 + 5 * k] > 0.5
        gap = np.linalg.norm(point, axis=-1)
        normal = point / np.maximum(gap, 1e-12)[..., None]
        into = np.einsum("...d,...d->...", f, normal)
        along = f - into[..., None] * normal
        length = np.linalg.norm(along, axis=-1)
        slide = np.where(length[..., None] > 1e-6, along / np.maximum(length, 1e-6)[..., None], 0.0)
        near_wall = sensed & (gap < self.wall)
        push = np.where((near_wall & (into > 0))[..., None], slide, push)
        ahead_dist = np.where(seen & (cos > 0.5), dist, np.inf)
        ahead = ahead_dist.min(axis=-1)
        gate = np.clip((ahead - self.ahead_stop) / (self.ahead_free - self.ahead_stop), 0.0, 1.0)
        behind = np.where(seen & (cos < -0.3), dist, np.inf).min(axis=-1)
        wait = np.clip((self.wait_stop - behind) / (self.wait_stop - self.wait_full), 0.0, 1.0)
        gate = gate * np.where(np.isfinite(behind), wait, 1.0)
        u = gate[..., None] * push
        if self.rejoin_start is not None and self.rejoin_full is not None:
            nearest = np.where(seen, dist, np.inf).min(axis=-1)
            w = np.clip((nearest - self.rejoin_start) / (self.rejoin_full - self.rejoin_start), 0.0, 1.0)
            centre = np.where(seen[..., None], rel, 0.0).sum(axis=-2)
            norm = np.linalg.norm(centre, axis=-1)
            w = np.where(norm > 1e-9, w, 0.0)  # no neighbour seen, or all around it at one distance: nowhere to turn
            u = (1.0 - w)[..., None] * u + w[..., None] * centre / np.maximum(norm, 1e-9)[..., None]
            u = _off_near_wall(u, normal, near_wall)  # nor towards a near wall
        if self.backoff is not None and self.backoff_full is not None:
            j = ahead_dist.argmin(axis=-1)[..., None, None]
            towards = np.take_along_axis(rel, np.broadcast_to(j, (*j.shape[:-2], 1, 2)), axis=-2)[..., 0, :]
            some = np.isfinite(ahead)
            towards = np.where(some[..., None], towards, 0.0)  # argmin's slot 0 when none is ahead: nothing to back from
            w = np.clip((self.ahead_stop - ahead) / (self.ahead_stop - self.backoff_full), 0.0, 1.0)  # 0 if none ahead
            w = self.backoff * w / np.where(some, np.maximum(ahead, 1e-12), 1.0)  # w is 0 where none is ahead
            u = _off_near_wall(u - w[..., None] * towards, normal, near_wall)
            size = np.linalg.norm(u, axis=-1, keepdims=True)
            # cut to one unit where it backs off (and a float32 field's rounding excess); a raw gradient's push stays
            cut = (size > 1.0) & ((w > 0)[..., None] | (size < 1.0 + 1e-5))
            u = np.where(cut, u / np.maximum(size, 1e-12), u)
        if self.clear_stop is not None and self.clear_free is not None:
            some = seen & (dist > 1e-9)  # a direction to keep clear of: nothing from an unseen (maybe non-finite) slot
            unit = np.where(some[..., None], rel / np.maximum(dist, 1e-9)[..., None], 0.0)
            w = np.where(seen, 1.0 - np.clip((dist - self.clear_stop) / (self.clear_free - self.clear_stop), 0.0, 1.0), 0.0)
            for _ in range(2):
                for j in range(k):  # a sweep over the slots, nearest first
                    closing = np.maximum(np.einsum("...d,...d->...", u, unit[..., j, :]), 0.0)
                    u = u - (w[..., j] * closing)[..., None] * unit[..., j, :]
        return np.asarray(u, dtype=np.float64)

    def params(self) -> dict[str, float | None]:
        """The gate distances, the wall range (m), the back-off and the keep-clear distances:
        ``ConvoyPolicy(**params())`` acts the same."""
        keys = ("ahead_stop", "ahead_free", "wait_full", "wait_stop", "wall", "rejoin_start", "rejoin_full", "backoff",
                "backoff_full", "clear_stop", "clear_free")  # fmt: skip
        return {k: getattr(self, k) for k in keys}

    def __repr__(self) -> str:
        defaults = {k: p.default for k, p in inspect.signature(ConvoyPolicy).parameters.items()}
        changed = [f"{k}={v!r}" for k, v in self.params().items() if v != defaults[k]]  # a legacy convoy shows its gates
        return f"ConvoyPolicy({', '.join([f'residual={self.residual}', *changed])})"
