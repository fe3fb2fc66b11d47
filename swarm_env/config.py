"""Configuration of a swarm: the paper's Table 1 as defaults, validated on construction."""

from __future__ import annotations

import dataclasses
import difflib
import math
import numbers
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from swarm_env.fields import FIELD_NAMES, AttractantField, make_field
from swarm_env.obstacles import Obstacle

__all__ = ["LAYOUTS", "SwarmConfig", "make_layout", "parse_overrides", "sample_initial_positions"]

LAYOUTS = ("square", "rectangle", "hexagonal", "ring", "random")


def _check_real(name: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise TypeError(f"{name} must be a real number, got {type(value).__name__} {value!r}")
    if not math.isfinite(value):
        raise ValueError(f"{name} must be finite, got {value!r}")
    return float(value)


def _check_positive(name: str, value: Any) -> None:
    if _check_real(name, value) <= 0:
        raise ValueError(f"{name} must be > 0, got {value!r}")


def _check_nonnegative(name: str, value: Any) -> None:
    if _check_real(name, value) < 0:
        raise ValueError(f"{name} must be >= 0, got {value!r}")


def _check_int(name: str, value: Any, minimum: int) -> None:
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise TypeError(f"{name} must be an int, got {type(value).__name__} {value!r}")
    if value < minimum:
        raise ValueError(f"{name} must be >= {minimum}, got {value!r}")


def describe_field(name: str, value: Any) -> Any:
    """One :class:`SwarmConfig` field as :meth:`SwarmConfig.describe` gives it."""
    if name == "obstacles":
        return [repr(o) for o in value]
    if name == "field" and not isinstance(value, str):
        return repr(value)
    return value


def unknown_option_error(kind: str, name: str, valid: Sequence[str]) -> TypeError:
    """A TypeError for a misspelled option, with the closest valid names (VMAS-style strictness)."""
    close = difflib.get_close_matches(name, valid, n=3)
    hint = f" Did you mean {' or '.join(map(repr, close))}?" if close else ""
    return TypeError(f"unknown {kind} option {name!r}.{hint} Valid options: {', '.join(sorted(valid))}")


@dataclass(frozen=True)
class SwarmConfig:
    """Everything that defines a swarm task. Defaults are the paper's Table 1 (Case 1).

    Physical parameters (paper symbol in brackets):
        n_robots: number of robots |N| (>= 2).
        m: robot mass [m] (> 0). eta: viscous damping [eta] (> 0).
        k_F: weight of the inter-robot term f_F, eq. (4). k_P: weight of the attractant term f_P, eq. (5).
        k_O, d_o: weight and range of the obstacle term f_O, eq. (3) (not given in the paper; only
            used when there are obstacles).
        r_c: nominal inter-robot distance. r_s: safe distance (0 < r_s < r_c). r_v: visible range.
        A, wavelength: amplitude and wavelength lambda of the periodic field, eq. (19).
        T_c: control period (s): the input is held constant over it (zero-order hold).
        u_max: actuator bound, a box |u_x|, |u_y| <= u_max (N); ``None`` = unbounded. The default 200 N
            does not bind in the paper's cases (see README "Actuator bound").

    Scenario:
        layout: initial formation, one of ``LAYOUTS`` (grids at spacing r_c, centred on layout_center),
            or set ``initial_positions``. layout_shape: (columns, rows) for the grid layouts.
        layout_center: (x, y) the layout is centred on (default the origin, where the periodic field's
            gradient flips sign; the paper does not say where its swarm starts).
        init_noise: half-width of the uniform perturbation of every initial coordinate (paper: 0.1 m).
        field: "none", "periodic" (eq. 19), "source", or an :class:`AttractantField` object.
        field_period: T_f (s) of the periodic field. source: position of the "source" field's source.
        normalize_gradient: eq. (5) as written (grad c / ||grad c||); False uses k_P grad c.
        obstacles: tuple of :class:`Obstacle` objects (circles, wall segments, your own).
        max_steps: episode length in control periods (default 1500 = 30 s).
        n_neighbors: K, how many nearest neighbours each robot observes.

    Rewards belong to the task (:mod:`swarm_env.tasks`), not to the swarm.
    """

    n_robots: int = 20
    m: float = 1.0
    eta: float = 20.0
    k_F: float = 40.0
    k_P: float = 4.0
    k_O: float = 10.0
    d_o: float = 1.0
    r_c: float = 1.0
    r_s: float = 0.8
    r_v: float = 1.5
    A: float = 0.01
    wavelength: float = 32.0
    T_c: float = 0.02
    u_max: float | None = 200.0
    layout: str = "square"
    layout_shape: tuple[int, int] | None = None
    initial_positions: tuple[tuple[float, float], ...] | None = None
    layout_center: tuple[float, float] = (0.0, 0.0)
    init_noise: float = 0.1
    field: Any = "periodic"
    field_period: float = 8.0
    source: tuple[float, float] = (10.0, 0.0)
    normalize_gradient: bool = True
    obstacles: tuple[Obstacle, ...] = ()
    max_steps: int = 1500
    n_neighbors: int = 8

    def __post_init__(self) -> None:
        _check_int("n_robots", self.n_robots, 2)
        for name in ("m", "eta", "r_c", "r_s", "r_v", "A", "wavelength", "T_c", "d_o", "field_period"):
            _check_positive(name, getattr(self, name))
        for name in ("k_F", "k_P", "k_O", "init_noise"):
            _check_nonnegative(name, getattr(self, name))
        if self.r_s >= self.r_c:
            raise ValueError(f"r_s must be in (0, r_c) = (0, {self.r_c}), got r_s={self.r_s}")
        if self.r_v <= self.r_s:
            raise ValueError(
                f"r_v must be > r_s = {self.r_s} (robots must see a neighbour before it is too close), got r_v={self.r_v}"
            )
        if self.u_max is not None:
            _check_positive("u_max", self.u_max)
        if not isinstance(self.layout, str) or self.layout not in LAYOUTS:
            raise ValueError(f"layout must be one of {LAYOUTS}, got {self.layout!r}")
        if self.layout_shape is not None:
            if len(self.layout_shape) != 2:
                raise ValueError(f"layout_shape must be (columns, rows), got {self.layout_shape!r}")
            for k in self.layout_shape:
                _check_int("layout_shape entries", k, 1)
            cols, rows = self.layout_shape
            if cols * rows < self.n_robots:
                raise ValueError(f"layout_shape {self.layout_shape} has {cols * rows} places for n_robots={self.n_robots}")
        if self.initial_positions is not None:
            pos = np.asarray(self.initial_positions, dtype=np.float64)
            if pos.shape != (self.n_robots, 2) or not np.all(np.isfinite(pos)):
                raise ValueError(
                    f"initial_positions must be finite with shape (n_robots, 2) = ({self.n_robots}, 2), got shape {pos.shape}"
                )
            object.__setattr__(self, "initial_positions", tuple(map(tuple, pos.tolist())))
        if not isinstance(self.field, AttractantField | str) and not hasattr(self.field, "gradient"):
            raise TypeError(f"field must be one of {FIELD_NAMES} or an AttractantField, got {self.field!r}")
        if isinstance(self.field, str) and self.field not in FIELD_NAMES:
            raise ValueError(f"field must be one of {FIELD_NAMES} or an AttractantField, got {self.field!r}")
        centre = np.asarray(self.layout_center, dtype=np.float64)
        if centre.shape != (2,) or not np.all(np.isfinite(centre)):
            raise ValueError(f"layout_center must be a finite (x, y) point, got {self.layout_center!r}")
        object.__setattr__(self, "layout_center", (float(centre[0]), float(centre[1])))
        src = np.asarray(self.source, dtype=np.float64)
        if src.shape != (2,) or not np.all(np.isfinite(src)):
            raise ValueError(f"source must be a finite (x, y) point, got {self.source!r}")
        if not isinstance(self.normalize_gradient, bool):
            raise TypeError(f"normalize_gradient must be a bool, got {self.normalize_gradient!r}")
        object.__setattr__(self, "obstacles", tuple(self.obstacles))
        for obs in self.obstacles:
            if not hasattr(obs, "nearest_point"):
                raise TypeError(f"obstacles must have a nearest_point(positions) method, got {obs!r}")
        _check_int("max_steps", self.max_steps, 1)
        _check_int("n_neighbors", self.n_neighbors, 1)

    # ------------------------------------------------------------------ constructors
    @classmethod
    def paper_case(cls, case: int, **overrides: Any) -> SwarmConfig:
        """The paper's simulation cases (section 4), with the periodic field (19).

        * Case 1: 20 robots, square (5 x 4 grid), eta = 20.
        * Case 2: 36 robots, rectangle (9 x 4 grid), eta = 20.
        * Case 3: 20 robots, square (5 x 4 grid), eta = 5.

        Every case perturbs the initial positions uniformly by +-0.1 m. Extra keyword arguments
        override any field (``SwarmConfig.paper_case(3, field_period=2.0)``).
        """
        cases = {
            1: {"n_robots": 20, "layout": "square", "eta": 20.0},
            2: {"n_robots": 36, "layout": "rectangle", "eta": 20.0},
            3: {"n_robots": 20, "layout": "square", "eta": 5.0},
        }
        if case not in cases:
            raise ValueError(f"case must be 1, 2 or 3, got {case!r}")
        return cls().replace(**{"field": "periodic", "init_noise": 0.1, **cases[case], **overrides})

    @classmethod
    def resolve(cls, config: SwarmConfig | int | None = None, **overrides: Any) -> SwarmConfig:
        """The configuration a front end runs: ``config`` (a :class:`SwarmConfig`, a paper case 1-3, or
        None for Case 1) with ``overrides`` applied (a misspelled field raises ``TypeError``)."""
        if config is None:
            config = cls.paper_case(1)
        elif isinstance(config, numbers.Integral) and not isinstance(config, bool):
            config = cls.paper_case(int(config))
        elif not isinstance(config, SwarmConfig):
            raise TypeError(f"config must be a SwarmConfig, a paper case (1, 2 or 3) or None, got {type(config).__name__}")
        return config.replace(**overrides) if overrides else config

    def describe(self) -> dict[str, Any]:
        """Every field as plain JSON-friendly values (for run.json and config.json): the field by its
        name (or an object's repr), obstacles as a list of their reprs."""
        return {f.name: describe_field(f.name, getattr(self, f.name)) for f in dataclasses.fields(self)}

    def replace(self, **overrides: Any) -> SwarmConfig:
        """A copy with some fields changed; a misspelled field name raises TypeError."""
        valid = [f.name for f in dataclasses.fields(self)]
        for name in overrides:
            if name not in valid:
                raise unknown_option_error("SwarmConfig", name, valid)
        return dataclasses.replace(self, **overrides)

    # ------------------------------------------------------------------ derived objects
    def make_field(self) -> AttractantField:
        """The attractant field object this configuration describes."""
        if self.field == "periodic":
            return make_field("periodic", amplitude=self.A, wavelength=self.wavelength, period=self.field_period)
        if self.field == "source":
            return make_field("source", source=self.source)
        return make_field(self.field)

    def grid_shape(self) -> tuple[int, int]:
        """(columns, rows) of the grid layouts."""
        if self.layout_shape is not None:
            return self.layout_shape
        n = self.n_robots
        cols = math.ceil(math.sqrt(n)) if self.layout == "square" else math.ceil(math.sqrt(n * 9 / 4))
        return cols, math.ceil(n / cols)


#: Fields that hold objects, not values: they cannot be given as text (``--set``).
_OBJECT_FIELDS = ("obstacles",)


def parse_overrides(pairs: Sequence[str], base: SwarmConfig | None = None) -> dict[str, Any]:
    """Parse ``FIELD=VALUE`` strings (the CLI's ``--set``) into SwarmConfig overrides, validated.

    VALUE is a Python literal (``0.5``, ``None``, ``(8, 0)``; ``true``/``false`` and ``8,0`` are
    accepted too) or a bare word for text fields (``layout=hexagonal``). Integers given for float
    fields become floats, so ``--set eta=5`` and ``--set eta=5.0`` are the same run. The result is
    checked by building ``base.replace(**overrides)`` (default: Case 1), so a bad value fails here with
    the same message as in the Python API, prefixed by the pair that caused it.
    """
    import ast

    base = base if base is not None else SwarmConfig.paper_case(1)
    fields = {f.name: f for f in dataclasses.fields(SwarmConfig)}
    out: dict[str, Any] = {}
    for pair in pairs:
        name, sep, text = str(pair).partition("=")
        name, text = name.strip(), text.strip()
        if not sep or not name or not text:
            raise ValueError(f"--set takes FIELD=VALUE (a SwarmConfig field, e.g. m=0.5), got {pair!r}")
        if name not in fields:
            raise ValueError(f"--set {pair}: {unknown_option_error('SwarmConfig', name, list(fields))}")
        if name in _OBJECT_FIELDS:
            raise ValueError(f"--set {pair}: {name} holds objects; set it from Python (SwarmConfig(..., {name}=...))")
        if name in out:
            raise ValueError(f"--set {name} is given twice")
        low = text.lower()
        value: Any
        default = getattr(base, name)
        if low in ("true", "false"):
            value = low == "true"
        elif low == "none":
            value = "none" if isinstance(default, str) else None  # field=none is the field named "none"
        else:
            try:
                value = ast.literal_eval(text)
            except (ValueError, SyntaxError):
                value = text  # a bare word: layout=hexagonal, field=none
        if isinstance(value, tuple | list):
            value = tuple(value)
        if isinstance(default, float) and isinstance(value, int) and not isinstance(value, bool):
            value = float(value)
        if isinstance(default, tuple) and isinstance(value, tuple):
            value = tuple(float(v) if isinstance(v, int) and isinstance(default[0], float) else v for v in value)
        out[name] = value
    try:
        base.replace(**out)
    except (TypeError, ValueError) as exc:
        given = " ".join(f"{k}={v!r}" for k, v in out.items())
        raise ValueError(f"--set {given}: {exc}") from None
    return out


def make_layout(config: SwarmConfig, rng: np.random.Generator | None = None) -> NDArray[np.float64]:
    """Nominal initial positions (n_robots, 2), centred on ``config.layout_center``, before the perturbation.

    "square"/"rectangle" are grids at spacing r_c filled row by row ((5, 4) for 20 robots, (9, 4)
    for 36); "hexagonal" a triangular lattice at spacing r_c; "ring" a circle with neighbours r_c apart;
    "random" a uniform disc with pairwise spacing >= r_c (vectorised dart throwing, any N; needs ``rng``).
    """
    n, s = config.n_robots, config.r_c
    if config.initial_positions is not None:
        return np.array(config.initial_positions, dtype=np.float64)
    if config.layout in ("square", "rectangle"):
        cols, _ = config.grid_shape()
        idx = np.arange(n)
        pos = np.stack([idx % cols, idx // cols], axis=1).astype(np.float64) * s
    elif config.layout == "hexagonal":
        cols = math.ceil(math.sqrt(n))
        idx = np.arange(n)
        row = idx // cols
        pos = np.stack([(idx % cols) + 0.5 * (row % 2), row * math.sqrt(3) / 2], axis=1) * s
    elif config.layout == "ring":
        radius = s / (2 * math.sin(math.pi / n))  # neighbouring robots exactly r_c apart
        ang = 2 * math.pi * np.arange(n) / n
        pos = radius * np.stack([np.cos(ang), np.sin(ang)], axis=1)
    else:  # random
        if rng is None:
            raise ValueError("layout='random' needs an rng")
        pos = _random_disc(n, s, rng)
    return pos - 0.5 * (pos.min(axis=0) + pos.max(axis=0)) + np.asarray(config.layout_center)


def _random_disc(n: int, spacing: float, rng: np.random.Generator) -> NDArray[np.float64]:
    """n points uniform in a disc, no two closer than ``spacing``: random sequential addition in rounds.

    Each round draws a batch of candidates, drops those within ``spacing`` of an accepted point (k-d
    tree query) and, of each conflicting pair of candidates, the later one; the disc (area 2.27 n
    spacing^2, a packing fraction of 0.35, well below the 0.547 where random addition jams) fills in
    a few rounds for any n, where a point-by-point loop costs O(n^2).
    """
    from scipy.spatial import cKDTree

    radius = spacing * math.sqrt(n) * 0.85
    pts = np.zeros((0, 2))
    for _ in range(1000):
        need = n - len(pts)
        if need <= 0:
            break
        m = max(4 * need, 64)
        r, a = radius * np.sqrt(rng.random(m)), 2 * math.pi * rng.random(m)
        cand = np.stack([r * np.cos(a), r * np.sin(a)], axis=1)
        if len(pts):
            d, _ = cKDTree(pts).query(cand, k=1)
            cand = cand[d >= spacing]
        clash = cKDTree(cand).query_pairs(spacing * (1 - 1e-12), output_type="ndarray")
        keep = np.ones(len(cand), dtype=bool)
        keep[clash.max(axis=1) if len(clash) else []] = False
        pts = np.concatenate([pts, cand[keep][:need]])
    else:  # pragma: no cover - the disc is sized to hold n points easily
        raise RuntimeError("could not place robots for layout='random'")
    return pts


def sample_initial_positions(config: SwarmConfig, rng: np.random.Generator, k: int = 1) -> NDArray[np.float64]:
    """``k`` perturbed initial layouts (k, robots, 2): the nominal layout plus U(-init_noise, init_noise) per coordinate.

    Every pair of a start is at least ``r_s`` apart (the start is in the CBF filter's safe set): where
    the perturbation brings two robots closer (possible in the hexagonal and ring layouts, whose
    neighbours sit at r_c and move up to 2 sqrt(2) init_noise towards each other), the later robot's
    perturbation is drawn again. Swarm after swarm draws from ``rng`` (for ``layout="random"`` its
    layout, then its noise), so swarm 0 of a batch starts where a single swarm with the same seed
    starts, in every front end. A batch in which no swarm needs a redraw takes exactly the plain uniform
    draws (so do the paper's grids, which cannot start a pair closer than r_s); after a redraw the
    stream's later numbers move.
    """
    n = config.n_robots
    noise = config.init_noise
    if config.layout != "random" or config.initial_positions is not None:
        nominal = make_layout(config)
        state = rng.bit_generator.state
        out = nominal + rng.uniform(-noise, noise, size=(k, n, 2))  # the same stream as k draws of (n, 2)
        if config.initial_positions is not None or not _too_close(out, config.r_s).any():
            return out  # the user's own layout is taken as given (a filtered reset still checks it)
        rng.bit_generator.state = state  # some swarm needs a redraw: swarm after swarm, as a single swarm draws
        return np.stack([_separated(config, nominal + rng.uniform(-noise, noise, size=(n, 2)), nominal, rng) for _ in range(k)])
    out = np.empty((k, n, 2))
    for s in range(k):
        nominal = make_layout(config, rng)
        out[s] = _separated(config, nominal + rng.uniform(-noise, noise, size=(n, 2)), nominal, rng)
    return out


def _too_close(positions: NDArray[np.float64], r_s: float) -> NDArray[np.bool_]:
    """Per swarm of (batch, robots, 2): does a pair start closer than ``r_s``?"""
    from swarm_env.neighbours import close_pairs

    s, i, j = close_pairs(positions, r_s)
    d2 = ((positions[s, i] - positions[s, j]) ** 2).sum(-1)
    out = np.zeros(len(positions), dtype=np.bool_)
    out[s[d2 < r_s * r_s]] = True
    return out


def _separated(
    config: SwarmConfig, start: NDArray[np.float64], nominal: NDArray[np.float64], rng: np.random.Generator
) -> NDArray[np.float64]:
    """``start`` (robots, 2) with the perturbation of the later robot of every pair closer than r_s drawn
    again, until no pair is (a ValueError if the nominal layout itself is too tight)."""
    from swarm_env.neighbours import close_pairs

    r_s, noise = config.r_s, config.init_noise
    for _ in range(1000):
        s, i, j = close_pairs(start[None], r_s)
        close = ((start[i] - start[j]) ** 2).sum(-1) < r_s * r_s
        if not close.any():
            return start
        redo = np.unique(j[close])
        start = start.copy()
        start[redo] = nominal[redo] + rng.uniform(-noise, noise, size=(len(redo), 2))
    raise ValueError(
        f"cannot start {config.n_robots} robots in the {config.layout!r} layout (spacing r_c = {config.r_c:g} m) with "
        f"init_noise = {noise:g} m and every pair at least r_s = {config.r_s:g} m apart; lower init_noise or raise r_c"
    )
