"""Trained stable-baselines3 policies as batched controllers: a saved model, or a training run folder.

A run folder (``swarm-env train --out``) holds ``model.zip``, ``config.json`` and, if used,
``normalization.npz``; :class:`RunPolicy` applies the saved observation normalization and reports
the run's residual mode, task and CBF settings, so the sweep and the evaluation run the policy as
it was trained. Needs the ``rl`` extra: ``pip install -c constraints.txt "swarm-env[rl]"``.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from swarm_env.tasks.base import CONTROL_OBS_LABELS, SITUATION_OBS_LABELS

__all__ = ["LivePolicy", "RunPolicy", "SB3Policy", "is_model_path", "load_policy", "run_state", "task_from_spec"]


def is_model_path(policy: Any) -> bool:
    """A saved SB3 model (``.zip``) or a training run folder (``swarm-env train --out``)."""
    return isinstance(policy, str | os.PathLike) and (str(policy).endswith(".zip") or os.path.isdir(policy))


def run_state(folder: str | os.PathLike[str]) -> str | None:
    """``"finished"`` for a training run folder (model.zip and config.json: the training writes
    config.json last), ``"unfinished"`` for a folder with some of a training's files but not both
    (stopped, or still running), None for any other folder."""
    f = Path(folder)
    if (f / "model.zip").exists() and (f / "config.json").exists():
        return "finished"
    if any((f / name).exists() for name in ("model.zip", "config.json", "progress.csv", "eval.csv")):
        return "unfinished"
    return None


def task_from_spec(spec: dict[str, Any]) -> Any:
    """Rebuild a built-in task from its :meth:`~swarm_env.tasks.Task.spec` (as saved in config.json)."""
    from swarm_env.tasks import TASKS, RewardWeights

    params = dict(spec)
    name = params.pop("name")
    if name not in TASKS:
        raise ValueError(f"the run's task {name!r} is not a built-in task ({sorted(TASKS)})")
    weights = params.pop("reward_weights", None)
    situation = bool(params.pop("observe_situation", False))  # a Task attribute, not every task's argument
    for key, value in list(params.items()):
        if isinstance(value, list):
            params[key] = tuple(value) if key == "source" else np.asarray(value)
    if weights is not None:
        params["reward"] = RewardWeights(**{k: v for k, v in weights.items() if k in RewardWeights.__dataclass_fields__})
    import inspect

    accepted = inspect.signature(TASKS[name]).parameters
    dropped = sorted(set(params) - set(accepted))
    if dropped:  # a run folder of an older release: its task's parameters that no longer exist
        import warnings

        warnings.warn(f"the run's {name!r} task has parameters this version does not take: {dropped} (ignored)", stacklevel=2)
    task = TASKS[name](**{k: v for k, v in params.items() if k in accepted})
    task.observe_situation = situation
    return task


def run_columns(width: int, model_width: int, control: bool, situation: bool) -> NDArray[np.int64] | None:
    """The columns of an observation row of ``width`` entries that a run trained on ``model_width``
    entries, with the control / situation blocks as recorded, reads (None: all of them).

    The blocks follow the task's own entries in the order control, situation (3 entries each): a row
    with both blocks holds the run's own in their places; a row with one block more than the run's
    layout, for a run trained with neither, holds the task's entries first."""
    if width == model_width:
        return None
    local = model_width - 3 * (int(control) + int(situation))
    if width == local + 6:
        cols = [np.arange(local)]
        if control:
            cols.append(np.arange(local, local + 3))
        if situation:
            cols.append(np.arange(local + 3, local + 6))
        return np.concatenate(cols)
    if width == local + 3 and not (control or situation):
        return np.arange(local)
    raise ValueError(
        f"a run trained on {model_width} entries per robot (control entries {control}, situation entries "
        f"{situation}) cannot read observations of {width} entries"
    )


class SB3Policy:
    """A saved stable-baselines3 model as a controller (loaded once, on the CPU).

    Two kinds of model are recognised from the model's observation space:

    * **per-robot** (observation shape ``(obs_dim,)``, action ``(2,)``): one policy shared by all
      robots, applied to every robot's local observation (how RL trains on the robot-slot VecEnv);
    * **centralized** (observation ``(N * obs_dim,)``, action ``(2N,)``): a model trained on
      ``SwarmCBF-v0``, applied to each swarm's flattened observation.

    The model's actions are clipped to [-1, 1] (its action space) and returned in action units;
    the pipeline scales them by ``action_scale``, as in every env.
    """

    path: str
    model: Any
    obs_dim: int

    def __init__(self, path: str, algo: str | None = None) -> None:
        try:
            import stable_baselines3 as sb3
        except ImportError as exc:  # pragma: no cover - optional extra
            from gymnasium.error import DependencyNotInstalled

            raise DependencyNotInstalled('SB3 policies need: pip install -c constraints.txt "swarm-env[rl]"') from exc
        names = ["PPO", "SAC", "TD3", "A2C", "DDPG"] if algo is None else [algo]  # a bare .zip: try each
        for name in names:
            cls = getattr(sb3, name, None)
            if cls is None or not hasattr(cls, "load"):
                raise ValueError(f"algo must name a stable_baselines3 algorithm class (PPO, SAC, ...), got {name!r}")
        self.path = str(path)
        if not os.path.exists(self.path):
            raise FileNotFoundError(f"no saved model at {self.path}")
        errors = []
        self.model = None
        for name in names:
            try:
                self.model = getattr(sb3, name).load(self.path, device="cpu")
                break
            except Exception as exc:  # SB3 raises AssertionError/KeyError/TypeError/BadZipFile for other files
                errors.append(f"{name}: {type(exc).__name__}")
        if self.model is None:
            raise ValueError(f"{self.path} is not a saved stable-baselines3 model ({', '.join(errors)})")
        self.obs_dim = int(np.prod(self.model.observation_space.shape))

    def __call__(self, obs: NDArray[np.float32]) -> NDArray[np.float64]:
        b, n, d = obs.shape
        blocks = (len(CONTROL_OBS_LABELS), len(CONTROL_OBS_LABELS) + len(SITUATION_OBS_LABELS))
        # a policy trained without the control or the situation entries appended, on a task that observes them:
        # the same first entries per robot (the blocks come last), for a per-robot or a centralized model
        own = self.obs_dim // n if self.obs_dim % n == 0 and d - self.obs_dim // n in blocks else self.obs_dim
        if d - own in blocks:
            obs, d = obs[..., :own], own
        if self.obs_dim == d:  # per-robot policy
            act, _ = self.model.predict(obs.reshape(b * n, d), deterministic=True)
        elif self.obs_dim == n * d:  # centralized SwarmCBF-v0 policy
            act, _ = self.model.predict(obs.reshape(b, n * d), deterministic=True)
        else:
            raise ValueError(
                f"the model at {self.path} takes observations of size {self.obs_dim}; this swarm gives {d} per robot "
                f"({n * d} per swarm): it was trained on another configuration"
            )
        return _robot_actions(act, b, n)

    def __repr__(self) -> str:
        return f"SB3Policy({self.path!r})"


class RunPolicy:
    """A trained run folder as a controller: local observations (swarms, robots, obs_dim) to actions.

    Applies the saved observation normalization and reports the run's residual mode, task and
    CBF settings (``residual``, ``task``, ``gamma``, ``condition``), so the sweep and the
    evaluation run the policy as it was trained. A run trained as a correction to a hand-written
    controller (``residual_to``) adds that controller's action to the policy's.
    """

    def __init__(self, folder: str | Path) -> None:
        folder = Path(folder)
        if run_state(folder) != "finished":
            raise FileNotFoundError(f"{folder} is not a training run folder (needs model.zip and config.json)")
        try:
            info = json.loads((folder / "config.json").read_text())
        except json.JSONDecodeError as exc:
            raise ValueError(f"{folder / 'config.json'} is not valid JSON: {exc}") from None
        if not isinstance(info, dict) or "train" not in info:
            raise ValueError(f"{folder / 'config.json'} is not a swarm-env training config")
        self.path = str(folder)
        self.info = info
        self.model = SB3Policy(str(folder / "model.zip"), algo=str(info["train"].get("algo", "ppo")).upper())
        self.residual = bool(info.get("residual", False))
        self.gamma = info.get("gamma")
        self.condition = info.get("condition", info.get("cbf_condition", "sampled"))  # the key's former name too
        self.task_spec = info.get("task")
        #: whether the policy was trained with the control entries (gamma, condition) in its observation
        self.observe_control = bool((self.task_spec or {}).get("observe_control", False))
        #: whether it was trained with the situation entries (position, clock) in its observation
        self.observe_situation = bool((self.task_spec or {}).get("observe_situation", False))
        #: the hand-written controller the policy corrects (``TrainConfig.residual_to``), added to its actions
        self.residual_to = info["train"].get("residual_to")
        self._plus: Any = None
        if self.residual_to is not None:  # the teacher as trained (runs saved before "teacher" was recorded: the
            from swarm_env.policies.residual import PlusTeacher  # convoy's gates as then, without rejoining)

            params = (info.get("teacher") or {}).get("params", {})
            scale = info["train"].get("correction_scale", 1.0)
            self._plus = PlusTeacher(self._correction, str(self.residual_to), scale, params)
        self._norm = None
        if (folder / "normalization.npz").exists():
            z = np.load(folder / "normalization.npz")
            self._norm = (z["mean"], z["var"], float(z["clip_obs"]), float(z["epsilon"]))

    def __call__(self, obs: NDArray[np.float32]) -> NDArray[np.float64]:
        return self._correction(obs) if self._plus is None else self._plus(obs)

    def _correction(self, obs: NDArray[np.float32]) -> NDArray[np.float64]:
        """The network's action (the whole action without ``residual_to``)."""
        x = np.asarray(obs, dtype=np.float64)
        cols = run_columns(x.shape[-1], self.model.obs_dim, self.observe_control, self.observe_situation)
        x = x if cols is None else x[..., cols]  # a run of swarm-env train: one policy per robot
        if self._norm is not None:
            mean, var, clip, eps = self._norm
            x = np.clip((x - mean) / np.sqrt(var + eps), -clip, clip)
        return self.model(x.astype(np.float32))

    def task(self) -> Any:
        return task_from_spec(self.task_spec) if self.task_spec else None

    def __repr__(self) -> str:
        return f"RunPolicy({self.path!r})"


class LivePolicy:
    """The policy being trained as an evaluation controller: local observations (swarms, robots,
    obs_dim) to deterministic actions, through the VecNormalize statistics of the moment."""

    def __init__(self, model: Any, venv: Any, residual: bool) -> None:
        self.model, self.venv, self.residual = model, venv, residual

    def __call__(self, obs: Any) -> Any:
        b, n, d = obs.shape
        x = obs.reshape(b * n, d)
        if hasattr(self.venv, "normalize_obs"):
            x = self.venv.normalize_obs(x)
        act, _ = self.model.predict(x, deterministic=True)
        return _robot_actions(act, b, n)


def _robot_actions(act: Any, b: int, n: int) -> NDArray[np.float64]:
    """A model's predicted actions as (swarms, robots, 2) float64, clipped to its action space [-1, 1]."""
    return np.clip(np.asarray(act, dtype=np.float64), -1.0, 1.0).reshape(b, n, 2)


def load_policy(path: str | Path) -> Any:
    """A run folder (:class:`RunPolicy`) or a bare SB3 ``.zip`` (``SB3Policy``). A run folder's own
    ``model.zip`` loads as its folder, so that its normalization and the controller it corrects
    (``residual_to``) come with it."""
    p = Path(path)
    if p.is_dir():
        return RunPolicy(p)
    if p.suffix == ".zip":
        if not p.exists():
            raise FileNotFoundError(f"no saved model at {p}")
        if p.name == "model.zip" and (p.parent / "config.json").exists():
            return RunPolicy(p.parent)
        return SB3Policy(str(p))
    raise ValueError(f"a policy is a training run folder or a saved SB3 model (.zip), got {path!r}")
