"""The built-in tasks as a BenchMARL environment: train MAPPO, IPPO, MASAC, ... behind the CBF filter.

:class:`SwarmTask` is BenchMARL's task enum (``SwarmTask.GAP``, ``.PERIODIC``, ``.SOURCE``) and
:class:`SwarmTaskClass` its :class:`benchmarl.environments.TaskClass`, whose envs are
:class:`swarm_env.torchrl.SwarmEnv` (one batch of swarms, every robot an agent of the group
``"agents"``). The task's config (:class:`SwarmTaskConfig`) holds the episode length, the filter's
gamma and condition and any :class:`~swarm_env.SwarmConfig` override:

>>> from swarm_env.benchmarl import SwarmTask
>>> task = SwarmTask.GAP.get_task(config={"max_steps": 200, "gamma": 5.0})
>>> task.config["condition"]
'sampled'

Then, as for any BenchMARL task::

    from benchmarl.algorithms import MappoConfig
    from benchmarl.experiment import Experiment, ExperimentConfig
    from benchmarl.models import MlpConfig

    Experiment(task=task, algorithm_config=MappoConfig.get_from_yaml(), model_config=MlpConfig.get_from_yaml(),
               critic_model_config=MlpConfig.get_from_yaml(), seed=0, config=ExperimentConfig.get_from_yaml()).run()

BenchMARL's hydra entry point (``python -m benchmarl.run task=...``) reads tasks from BenchMARL's own
``conf`` folder only, so these tasks go through :class:`~benchmarl.experiment.Experiment` (see
``examples/benchmarl_mappo.py``). Requires the ``torchrl`` extra.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Any

try:
    import torch
    from benchmarl.environments import Task, TaskClass
    from tensordict import TensorDictBase
    from torchrl.data import Composite
    from torchrl.envs import EnvBase
except ImportError as exc:  # pragma: no cover - optional extra
    from gymnasium.error import DependencyNotInstalled

    msg = 'swarm_env.benchmarl needs benchmarl: pip install -c constraints.txt "swarm-env[torchrl]"'
    raise DependencyNotInstalled(msg) from exc

from swarm_env.torchrl import GROUP, SwarmEnv

__all__ = ["ALGORITHMS", "SwarmTask", "SwarmTaskClass", "SwarmTaskConfig", "evaluate_policy", "make_experiment"]

#: BenchMARL's continuous-action algorithms, by the names :func:`make_experiment` takes.
ALGORITHMS = ("mappo", "ippo", "masac", "isac", "maddpg", "iddpg")


@dataclasses.dataclass
class SwarmTaskConfig:
    """A swarm task's BenchMARL config (what BenchMARL's yaml files hold for its own tasks).

    ``max_steps``: control periods per episode (also BenchMARL's evaluation horizon); ``gamma``: the
    filter's gamma (None: no filter); ``condition``: ``"sampled"`` or ``"paper"``; ``overrides``:
    :class:`~swarm_env.SwarmConfig` fields and other control fields (``n_robots``, ``residual``, ...).
    """

    max_steps: int = 400
    gamma: Any = 5.0  # a number, a range "LOW:HIGH" (swarm_env.control.GammaRange) or None
    condition: str = "sampled"
    overrides: dict[str, Any] = dataclasses.field(default_factory=dict)


class SwarmTaskClass(TaskClass):
    """BenchMARL's view of a swarm task: how to build its envs and read their specs."""

    def get_env_fun(self, num_envs: int, continuous_actions: bool, seed: int | None, device: Any) -> Callable[[], EnvBase]:
        if not continuous_actions:
            raise ValueError("the swarm tasks have continuous actions only (forces); pick a continuous-action algorithm")
        from swarm_env.control import GammaRange

        cfg = SwarmTaskConfig(**self.config)
        task = self.name.lower()
        gamma = cfg.gamma
        if isinstance(gamma, str):
            gamma = GammaRange.parse(gamma)
        elif isinstance(gamma, dict):  # a GammaRange that went through BenchMARL's config (dataclasses.asdict)
            gamma = GammaRange(**gamma)

        def make() -> EnvBase:
            env = SwarmEnv(
                task=task,
                batch_size=num_envs,
                max_episode_steps=cfg.max_steps,
                device=device,
                gamma=gamma,
                condition=cfg.condition,
                **cfg.overrides,
            )
            if seed is not None:
                env.set_seed(seed)
            return env

        return make

    def supports_continuous_actions(self) -> bool:
        return True

    def supports_discrete_actions(self) -> bool:
        return False

    def has_render(self, env: EnvBase) -> bool:
        return False  # the clip of a policy comes from swarm-env's own renderer, not BenchMARL's evaluation

    def max_steps(self, env: EnvBase) -> int:
        return int(SwarmTaskConfig(**self.config).max_steps)

    def group_map(self, env: EnvBase) -> dict[str, list[str]]:
        return env.group_map  # type: ignore[return-value]

    def observation_spec(self, env: EnvBase) -> Composite:
        """What the policy sees: the group's observation (not the cost, nor the per-swarm infos)."""
        spec = env.full_observation_spec_unbatched.clone()
        del spec[(GROUP, "cost")]
        del spec["info"]
        return spec

    def info_spec(self, env: EnvBase) -> Composite | None:
        return None  # the per-swarm infos sit at the root ("info", key), which BenchMARL logs as collection/info/key

    def state_spec(self, env: EnvBase) -> Composite | None:
        return None  # a centralized critic sees every robot's observation

    def action_spec(self, env: EnvBase) -> Composite:
        return env.full_action_spec_unbatched

    def action_mask_spec(self, env: EnvBase) -> Composite | None:
        return None

    @staticmethod
    def env_name() -> str:
        return "swarm"

    @staticmethod
    def log_info(batch: TensorDictBase) -> dict[str, float]:
        """Per collected batch: the success of the episodes that ended in it, the collisions and the cost."""
        out = {
            "collection/swarm/collisions": float(batch.get(("next", "info", "collisions")).sum()),
            "collection/agents/cost": float(batch.get(("next", GROUP, "cost")).sum(dim=(-2, -1)).mean()),
        }
        done = batch.get(("next", "done")).squeeze(-1)
        if "success" in batch.get(("next", "info")).keys() and done.any():
            out["collection/swarm/success_at_end"] = float(batch.get(("next", "info", "success"))[done].to(torch.float32).mean())
        return out


class SwarmTask(Task):
    """The built-in swarm tasks as a BenchMARL task enum."""

    PERIODIC = None
    SOURCE = None
    GAP = None

    @staticmethod
    def associated_class() -> type[SwarmTaskClass]:
        return SwarmTaskClass

    def get_from_yaml(self, path: str | None = None) -> TaskClass:
        """The task with :class:`SwarmTaskConfig`'s defaults, or with the config in the yaml file ``path``
        (BenchMARL looks for its own tasks' yaml files in its package, where these have none)."""
        if path is None:
            return self.get_task(config=dataclasses.asdict(SwarmTaskConfig()))
        from benchmarl.utils import _read_yaml_config

        return self.get_task(config=dataclasses.asdict(SwarmTaskConfig(**_read_yaml_config(path))))

    def get_task(self, config: dict[str, Any] | None = None) -> TaskClass:
        """The task with ``config`` (missing entries take :class:`SwarmTaskConfig`'s defaults)."""
        if config is None:
            return self.get_from_yaml()
        known = {f.name for f in dataclasses.fields(SwarmTaskConfig)}
        unknown = sorted(set(config) - known)
        if unknown:
            raise TypeError(f"SwarmTask config: unknown entries {unknown}; known: {sorted(known)}")
        return SwarmTaskClass(name=self.name, config=dataclasses.asdict(SwarmTaskConfig(**config)))


def make_experiment(
    task: SwarmTask | TaskClass | str = "gap",
    algorithm: str = "mappo",
    *,
    frames: int = 4000,
    frames_per_batch: int = 1000,
    n_swarms: int = 4,
    seed: int = 0,
    save_folder: str | None = None,
    evaluation_episodes: int = 2,
    train_iters: int | None = None,
    task_config: dict[str, Any] | None = None,
) -> Any:
    """A BenchMARL :class:`~benchmarl.experiment.Experiment` on a swarm task with the algorithm's and
    the MLP's default configs, on the CPU, logging to csv only (no wandb).

    A BenchMARL frame is one step of one swarm (N robot transitions): ``frames`` in all, collected
    ``frames_per_batch`` per iteration from ``n_swarms`` swarms stepped together, evaluated on
    ``evaluation_episodes`` swarms after every iteration (0: no evaluation). ``train_iters``: passes over
    each batch in minibatches (on-policy) or optimizer steps per batch (off-policy); None keeps BenchMARL's
    defaults (45 and 1000). ``task_config`` goes to :class:`SwarmTaskConfig`.
    """
    from benchmarl import algorithms
    from benchmarl.experiment import Experiment, ExperimentConfig
    from benchmarl.models import MlpConfig

    if algorithm not in ALGORITHMS:
        raise ValueError(f"algorithm must be one of {ALGORITHMS}, got {algorithm!r}")
    for name, value in (("frames", frames), ("frames_per_batch", frames_per_batch), ("n_swarms", n_swarms)):
        if isinstance(value, bool) or not isinstance(value, int) or value < 1:
            raise ValueError(f"{name} must be an int >= 1, got {value!r}")
    if isinstance(task, str):
        names = [t.name.lower() for t in SwarmTask.__members__.values()]
        if task.lower() not in names:
            raise ValueError(f"task must be one of {names}, got {task!r}")
        task = getattr(SwarmTask, task.upper())
    if isinstance(task, SwarmTask):
        task = task.get_task(config=task_config or {})
    cfg = ExperimentConfig.get_from_yaml()
    cfg.sampling_device = cfg.train_device = cfg.buffer_device = "cpu"
    cfg.loggers, cfg.create_json, cfg.render = ["csv"], False, False
    cfg.save_folder = save_folder
    cfg.checkpoint_interval, cfg.checkpoint_at_end = 0, False
    cfg.max_n_frames = frames
    cfg.on_policy_collected_frames_per_batch = cfg.off_policy_collected_frames_per_batch = frames_per_batch
    cfg.on_policy_n_envs_per_worker = cfg.off_policy_n_envs_per_worker = n_swarms
    # minibatches of at most the batch: BenchMARL's defaults (6000 frames a batch) do not fit small budgets
    cfg.on_policy_minibatch_size = min(cfg.on_policy_minibatch_size, frames_per_batch)
    if train_iters is not None:
        if isinstance(train_iters, bool) or not isinstance(train_iters, int) or train_iters < 1:
            raise ValueError(f"train_iters must be an int >= 1 or None, got {train_iters!r}")
        cfg.on_policy_n_minibatch_iters = cfg.off_policy_n_optimizer_steps = train_iters
    cfg.evaluation = evaluation_episodes > 0
    cfg.evaluation_episodes = max(1, evaluation_episodes)
    cfg.evaluation_interval = frames_per_batch
    config_class = getattr(algorithms, f"{algorithm.capitalize()}Config")  # MappoConfig, MasacConfig, ...
    return Experiment(
        task=task,
        algorithm_config=config_class.get_from_yaml(),
        model_config=MlpConfig.get_from_yaml(),
        critic_model_config=MlpConfig.get_from_yaml(),
        seed=seed,
        config=cfg,
    )


def evaluate_policy(experiment: Any, n_swarms: int = 8, seed: int = 1000) -> dict[str, float]:
    """Run a trained experiment's policy (deterministic actions) for one episode on ``n_swarms`` fresh
    swarms of its task: mean final ``success``, total ``collisions`` and ``cost``, mean ``return`` per robot."""
    from torchrl.envs.utils import ExplorationType, set_exploration_type

    env = experiment.task.get_env_fun(num_envs=n_swarms, continuous_actions=True, seed=seed, device="cpu")()
    with torch.no_grad(), set_exploration_type(ExplorationType.DETERMINISTIC):
        td = env.rollout(experiment.max_steps, policy=experiment.policy, break_when_any_done=False)
    nxt = td.get("next")
    out = {
        "success": float(nxt.get(("info", "success"))[:, -1].mean()) if "success" in nxt.get("info").keys() else float("nan"),
        "collisions": float(nxt.get(("info", "collisions")).sum()),
        "cost": float(nxt.get((GROUP, "cost")).sum()),
        "return": float(nxt.get((GROUP, "reward")).sum(dim=1).mean()),
    }
    return out


class ExperimentPolicy:
    """A trained BenchMARL experiment's policy as a batched controller for
    :func:`swarm_env.evaluation.episodes.evaluate`: local observations (swarms, robots, obs_dim) to
    its deterministic actions (swarms, robots, 2), so it runs under the same evaluation protocol
    (start states, gammas, statistics) as the SB3 policies and the hand-written baselines."""

    def __init__(self, experiment: Any) -> None:
        self.policy = experiment.policy
        overrides = dict(getattr(experiment.task, "config", {}) or {}).get("overrides", {})
        #: the actions correct the base model, as the task trained them (``overrides={"residual": True}``)
        self.residual = bool(overrides.get("residual", False))

    def __call__(self, obs: Any) -> Any:
        import numpy as np
        from tensordict import TensorDict
        from torchrl.envs.utils import ExplorationType, set_exploration_type

        b = obs.shape[0]
        td = TensorDict({(GROUP, "observation"): torch.as_tensor(np.asarray(obs, dtype=np.float32))}, batch_size=[b])
        with torch.no_grad(), set_exploration_type(ExplorationType.DETERMINISTIC):
            out = self.policy(td)
        return np.clip(out.get((GROUP, "action")).numpy().astype(np.float64), -1.0, 1.0)
