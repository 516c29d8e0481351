"""Checks of a composed training config: one line naming the key, the bad value and what is allowed.

Also the project's optional parts (extras): an option that needs one which is not
installed gets a one-line ``pip install -e ".[<extra>]"``, before any work starts,
instead of a traceback from inside Hydra or half-way through a run.
"""

from __future__ import annotations

import importlib.util
import math
from functools import lru_cache
from numbers import Integral

from omegaconf import DictConfig

from torchrl_delight.study.envs import REWARD_SHAPINGS, check_task_params, describe, is_own_task, needs_dmc, needs_mujoco, task_params
from torchrl_delight.arguments import (
    ENTROPY_BONUSES, GATE_KINDS, SURPRISAL_PAIRINGS, TEMPERATURES, check_kondo_arguments, is_real_number,
)

FAMILIES = ("pg", "dqn", "ppo", "ppo_pg", "actor_learner")
# The families whose loops step Gymnasium tasks only (not the study's own TorchRL tasks, env=digits, env=reverse).
GYMNASIUM_FAMILIES = ("pg", "dqn", "ppo", "ppo_pg")
# The families trained by PPO's loop (trainers/ppo.py): PPO, and the delight gate in its loop (ppo_dg, ppo_pg).
PPO_LOOP_FAMILIES = ("ppo", "ppo_pg")
RESUME_MODES = (False, True, "auto")
SHAPED_ENV_IDS = ("MountainCar-v0",)
CONTINUOUS_SURPRISAL_CLIP = 10.0
# mc: Monte-Carlo returns minus the value baseline (TD(1), the study's) | gae: TorchRL's GAE.
ADVANTAGE_ESTIMATORS = ("mc", "gae")


class ConfigError(ValueError):
    """A config value that train.py refuses, with a one-line message."""


# The actor-learner loop (family actor_learner, trainers/actor_learner.py): its methods' actor terms
# (method.term), where its actors run (actors.backend) and how a lag is drawn (actors.lag_mode).
ACTOR_TERMS = ("delight", "importance", "ppo", "vtrace", "supervised")
ACTOR_BACKENDS = ("inline", "process", "ray")
LAG_MODES = ("fixed", "uniform")
EXCLUDE_BROKEN = ("none", "baseline", "loss", "both")
MAX_ACTOR_BITS = 16
# The Kondo gate (method.gate=kondo): the loops whose delight term takes it, and the options that choose its kept set.
KONDO_FAMILIES = ("ppo_pg", "actor_learner")
KONDO_KEYS = ("keep_fraction", "price", "stochastic")


# extra -> the module it provides (what is looked for; nothing is imported).
EXTRA_MODULES = {
    "tensorboard": "tensorboard",
    "slurm": "hydra_plugins.hydra_submitit_launcher",
    "optuna": "hydra_plugins.hydra_optuna_sweeper",
    "mujoco": "mujoco",
    "dmc": "dm_control",
    "digits": "sklearn",
    "ray": "ray",
}
# Hydra config-group choices that come from a plugin of an extra.
PLUGIN_CHOICES = {
    ("hydra/launcher", "cluster"): "slurm",
    ("hydra/launcher", "submitit_slurm"): "slurm",
    ("hydra/launcher", "submitit_local"): "slurm",
    ("hydra/sweeper", "optuna"): "optuna",
}


def is_installed(module: str) -> bool:
    try:
        return importlib.util.find_spec(module) is not None
    except (ImportError, ValueError):  # a parent package is missing, or the module is blocked
        return False


def require(extra: str, option: str) -> None:
    """Raise :class:`ConfigError` if ``option`` (as the user wrote it) needs ``extra`` and it is missing."""
    if not is_installed(EXTRA_MODULES[extra]):
        raise ConfigError(f'{option} needs the {extra} extra, which is not installed: pip install -e ".[{extra}]"')


def require_plugin(group: str, choice: str) -> None:
    """:func:`require` for a Hydra group choice such as ``hydra/launcher=cluster``; other choices pass."""
    extra = PLUGIN_CHOICES.get((group.lstrip("+~"), choice))
    if extra is not None:
        require(extra, f"{group}={choice}")


def _is_integer(value) -> bool:
    """An integer that is not a bool, the way :func:`is_real_number` reads a number."""
    return isinstance(value, Integral) and not isinstance(value, bool)


def _positive(key: str, value, integer: bool = False) -> None:
    number = _is_integer(value) if integer else is_real_number(value)
    if not (number and math.isfinite(value) and value > 0):
        what = "a positive integer" if integer else "a finite positive number"
        raise ConfigError(f"{key}={value!r} is not allowed: must be {what}")


def _non_negative_int(key: str, value) -> None:
    if not _is_integer(value) or value < 0:
        raise ConfigError(f"{key}={value!r} is not allowed: must be an integer >= 0")


def _unit_interval(key: str, value) -> None:
    if not (is_real_number(value) and 0 <= value <= 1):
        raise ConfigError(f"{key}={value!r} is not allowed: must be a number in [0, 1]")


def _same(value, allowed) -> bool:
    """``value == allowed`` without Python's ``1 == True`` and ``0 == False`` (``resume=1`` is no choice)."""
    return type(value) is type(allowed) and value == allowed if isinstance(value, bool) or isinstance(allowed, bool) else value == allowed


def _choice(key: str, value, allowed) -> None:
    if not any(_same(value, a) for a in allowed):
        names = ", ".join(str(a).lower() if isinstance(a, bool) else str(a) for a in allowed)
        raise ConfigError(f"{key}={value!r} is not allowed: choose one of {names}")


@lru_cache(maxsize=None)
def _task(env_id: str) -> dict:
    try:
        return describe(env_id)
    except Exception as error:  # gymnasium raises several kinds for unknown or broken ids
        raise ConfigError(f"env.id={env_id!r} is not a Gymnasium environment this install can make ({type(error).__name__})") from None


def budget(cfg) -> tuple[int | None, int | None]:
    """A run's budget: (episodes, env steps), each None where there is none; it stops at
    whichever comes first (an episode in progress is finished). ``episodes`` and
    ``env_steps`` override the task's own ``env.episodes`` and ``env.env_steps`` (for PPO's loop,
    ``env.ppo.episodes`` and ``env.ppo.env_steps`` where the task sets either). The actor-learner loop's
    first budget is in learner updates instead of episodes: ``updates``, else the task's ``env.learner_updates``."""
    env = cfg["env"]
    if (cfg.get("method") or {}).get("family") == "actor_learner":  # rows are learner updates
        updates = cfg.get("updates") if cfg.get("updates") is not None else env.get("learner_updates")
        steps = cfg.get("env_steps") if cfg.get("env_steps") is not None else env.get("env_steps")
        return (None if updates is None else int(updates)), (None if steps is None else int(steps))
    episodes = cfg["episodes"] if cfg["episodes"] is not None else env.get("episodes")
    steps = cfg.get("env_steps") if cfg.get("env_steps") is not None else env.get("env_steps")
    own = env.get("ppo") if (cfg.get("method") or {}).get("family") in PPO_LOOP_FAMILIES else None
    if own is not None and ("episodes" in own or "env_steps" in own):  # the task's budget for PPO's loop
        episodes = cfg["episodes"] if cfg["episodes"] is not None else own.get("episodes")
        steps = cfg.get("env_steps") if cfg.get("env_steps") is not None else own.get("env_steps")
    return (None if episodes is None else int(episodes)), (None if steps is None else int(steps))


class Plain(dict):
    """A plain (resolved) config read as a DictConfig is: ``cfg.key``, ``cfg["key"]``, ``cfg.get``.

    The command-line check validates a large sweep's jobs on these: copying a plain dict
    costs a small fraction of copying a DictConfig.
    """

    def __init__(self, values=()):
        super().__init__((k, Plain(v) if isinstance(v, dict) and not isinstance(v, Plain) else v) for k, v in dict(values).items())

    def __getattr__(self, key):
        try:
            return self[key]
        except KeyError:
            raise AttributeError(key) from None


def validate(cfg: DictConfig) -> None:
    """Raise :class:`ConfigError` for the first value of ``cfg`` that training would reject."""
    try:
        _validate(cfg)
    except ConfigError:
        raise
    except (AttributeError, KeyError, TypeError) as error:  # a node replaced or deleted (population=4, ~eta)
        raise ConfigError(f"the config lacks an option train.py needs ({type(error).__name__}: {error}); "
                          "set options, not whole groups, on the command line (e.g. population.size=4)") from None


def _validate(cfg: DictConfig) -> None:
    _positive("eta", cfg.eta)
    for key in ("episodes", "env_steps"):
        if cfg[key] is not None:
            _positive(key, cfg[key], integer=True)
    _non_negative_int("seed", cfg.seed)
    _positive("episodes_per_batch", cfg.episodes_per_batch, integer=True)
    _positive("threads", cfg.threads, integer=True)
    _choice("collector", cfg.collector, ("fast", "torchrl"))
    _choice("device", cfg.device, ("cpu",))
    _choice("logger", cfg.logger, ("csv", "tensorboard"))
    if cfg.logger == "tensorboard":
        require("tensorboard", "logger=tensorboard")
    _choice("resume", cfg.resume, RESUME_MODES)
    _choice("progress", cfg.progress, (True, False))
    _choice("optim.fused", cfg.optim.fused, (True, False))
    _non_negative_int("checkpoint_every", cfg.checkpoint_every)
    _positive("population.size", cfg.population.size, integer=True)
    if cfg.population.size > 1 and cfg.collector == "torchrl":
        raise ConfigError(
            f"collector=torchrl is not allowed with population.size={cfg.population.size}: "
            "TorchRL's collector runs solo runs only; use collector=fast"
        )
    if cfg.population.size > 1 and cfg.buffer.prioritized:
        raise ConfigError(
            f"buffer.prioritized=true is not allowed with population.size={cfg.population.size}: "
            "prioritized replay (TorchRL's buffer) runs solo runs only; use population.size=1"
        )

    env = cfg.env
    if is_own_task(env.id):
        _check_own_task(cfg)
    for key in ("episodes", "env_steps"):
        if env[key] is not None:
            _positive(f"env.{key}", env[key], integer=True)
    if budget(cfg) == (None, None):
        raise ConfigError(f"env.episodes=None is not allowed with env.env_steps=None: env={env.name} needs a budget (either, or both)")
    _positive("env.hidden", env.hidden, integer=True)
    _positive("env.lr_policy", env.lr_policy)
    _positive("env.lr_value", env.lr_value)
    _unit_interval("env.gamma", env.gamma)
    _choice("env.reward_shaping", env.reward_shaping, REWARD_SHAPINGS)
    if env.reward_shaping != "none" and env.id not in SHAPED_ENV_IDS:
        raise ConfigError(
            f"env.reward_shaping={env.reward_shaping!r} is not allowed for env.id={env.id!r}: "
            f"shaping applies to {', '.join(SHAPED_ENV_IDS)} only; use none"
        )

    method = cfg.method
    _choice("method.family", method.family, FAMILIES)
    if method.family == "actor_learner":
        _check_actor_learner(cfg)
    else:
        _check_no_actor_options(cfg)
    if method.family in PPO_LOOP_FAMILIES:
        _check_ppo(method)
    if method.family != "ppo":
        _check_kondo(cfg)
        if method.gate != "kondo":
            _choice("method.gate", method.gate, (*GATE_KINDS, "kondo") if method.family in KONDO_FAMILIES else GATE_KINDS)
        if not (is_real_number(method.threshold) and math.isfinite(method.threshold)):
            raise ConfigError(f"method.threshold={method.threshold!r} is not allowed: must be a finite number")
        _choice("method.temperature", method.temperature, TEMPERATURES)
        _positive("method.temperature_floor", method.temperature_floor)
    if method.family in ("pg", "ppo_pg", "actor_learner") and method.surprisal_clip not in (None, "auto"):
        _positive("method.surprisal_clip", method.surprisal_clip)
    if method.family == "pg":
        _choice("method.normalize_advantage", method.normalize_advantage, (True, False))
        _choice("method.loss_critic_type", method.loss_critic_type, ("l1", "l2", "smooth_l1"))
        _choice("method.advantage", method.advantage, ADVANTAGE_ESTIMATORS)
        _unit_interval("method.gae_lambda", method.gae_lambda)
        _choice("method.surprisal_pairing", method.surprisal_pairing, SURPRISAL_PAIRINGS)
        _choice("method.entropy_bonus", method.entropy_bonus, ENTROPY_BONUSES)
    elif method.family == "dqn":
        _choice("method.loss_function", method.loss_function, ("l1", "l2", "smooth_l1"))
        _positive("method.target_update_episodes", method.target_update_episodes, integer=True)
        _non_negative_int("method.learning_starts", method.learning_starts)
        _positive("method.diagnostics_every", method.diagnostics_every, integer=True)
        for key in ("start", "end", "decay"):
            _unit_interval(f"method.epsilon.{key}", method.epsilon[key])
        _positive("buffer.size", cfg.buffer.size, integer=True)
        _positive("buffer.batch_size", cfg.buffer.batch_size, integer=True)
        _choice("buffer.prioritized", cfg.buffer.prioritized, (True, False))
        for key in ("alpha", "beta"):
            _unit_interval(f"buffer.{key}", cfg.buffer[key])

    if needs_mujoco(env.id):
        require("mujoco", f"env.id={env.id!r}")
    if needs_dmc(env.id):
        require("dmc", f"env.id={env.id!r}")
    task = _task(env.id)
    if task["n_actions"] is None and task["action_size"] is None:
        raise ConfigError(
            f"env.id={env.id!r} is not allowed: its actions are neither discrete nor a Box (train.py's agents need one of them)"
        )
    if task["action_size"] is not None:
        _check_continuous(cfg, task)


def _check_kondo(cfg) -> None:
    """``method.gate=kondo`` and its kept set (``method.keep_fraction`` or ``method.price``), where a loop takes it."""
    method = cfg.method
    if method.gate != "kondo":
        for key in KONDO_KEYS:
            value = method.get(key)
            if value is not None and value is not False:
                raise ConfigError(f"method.{key}={value!r} is not allowed with method.gate={method.gate!r}: it chooses the "
                                  "Kondo gate's kept set; add method.gate=kondo")
        return
    if method.family not in KONDO_FAMILIES or (method.family == "actor_learner" and method.term != "delight"):
        raise ConfigError(f"method.gate='kondo' is not allowed with method={method.name}: the Kondo gate is a gate of the "
                          "delight term of PPO's loop and of the actor-learner loop; use method=ppo_dg or method=async_dg")
    if cfg.env.id == "reverse":
        raise ConfigError("method.gate='kondo' is not allowed on env.id='reverse': the gate keeps whole samples, and a "
                          "reversal answer's delight is per token; use env=digits or a Gymnasium task")
    if method.get("stochastic"):
        raise ConfigError(f"method.stochastic={method.stochastic!r} is not allowed: the study's Kondo runs keep the top "
                          "method.keep_fraction or the rows above method.price (the draw's stream is not checkpointed); use false")
    if method.threshold != 0:
        raise ConfigError(f"method.threshold={method.threshold!r} is not allowed with method.gate='kondo': its lambda is "
                          "method.price; use 0")
    keep_fraction, price = method.get("keep_fraction"), method.get("price")
    if keep_fraction is None and price is None:
        raise ConfigError("method.gate='kondo' needs method.keep_fraction (the top share of the batch by delight, in (0, 1]) "
                          "or method.price (the delight a sample must exceed); got neither")
    if keep_fraction is not None and price is not None:
        raise ConfigError(f"method.keep_fraction={keep_fraction!r} is not allowed with method.price={price!r}: give one "
                          "(the top share of the batch by delight, or the delight a sample must exceed); set the other to null")
    try:
        check_kondo_arguments(keep_fraction=keep_fraction, price=price)
    except ValueError as error:
        message = str(error)
        for key in ("keep_fraction", "price"):
            message = message.replace(f"{key}=", f"method.{key}=").replace(f"{key} must", f"method.{key} must")
        raise ConfigError(message) from None


def _check_own_task(cfg) -> None:
    """The study's own tasks: their parameters, their extra, and a method whose loop trains them."""
    env, family = cfg.env, cfg.method.get("family")
    try:
        check_task_params(env.id, **task_params(env))
    except ValueError as error:
        raise ConfigError(str(error)) from None
    if env.id == "digits":
        require("digits", "env.id='digits'")
    if env.id == "reverse":  # the transformer's shape (study/transformer.py, reversal_model)
        for key in ("layers", "heads", "ff"):
            _positive(f"env.{key}", env[key], integer=True)
        _positive("env.hidden", env.hidden, integer=True)
        if env.hidden % env.heads:
            raise ConfigError(f"env.heads={env.heads!r} is not allowed with env.hidden={env.hidden!r}: the heads split the width evenly")
    if family in GYMNASIUM_FAMILIES:
        raise ConfigError(
            f"method={cfg.method.get('name')} is not allowed on env.id={env.id!r}: its loop ({family}) trains Gymnasium tasks only; "
            "use an actor-learner method"
        )


def _check_actor_learner(cfg) -> None:
    """The actor-learner loop's method and actors (``actors.*``): off by default, each refused in one line."""
    method, actors, env = cfg.method, cfg.actors, cfg.env
    if cfg.episodes is not None:
        raise ConfigError(
            f"episodes={cfg.episodes!r} is not allowed with method={method.name}: the actor-learner loop's budget is in "
            "learner updates; use updates=N (or env_steps=N)"
        )
    if cfg.get("updates") is not None:
        _positive("updates", cfg.updates, integer=True)
    if env.get("learner_updates") is not None:
        _positive("env.learner_updates", env.learner_updates, integer=True)
    _choice("method.term", method.term, ACTOR_TERMS)
    if method.temperature != "absolute":
        raise ConfigError(f"method.temperature={method.temperature!r} is not allowed with method={method.name}: "
                          "the actor-learner loop's gate takes eta as its temperature; use absolute")
    _unit_interval("method.gae_lambda", method.gae_lambda)
    for key in ("clip_epsilon", "rho_bar", "c_bar"):
        _positive(f"method.{key}", method[key])
    for key in ("is_cap", "max_grad_norm"):
        if method[key] is not None:
            _positive(f"method.{key}", method[key])
    _positive("method.eval_every", method.eval_every, integer=True)
    if method.term == "supervised" and env.id != "digits":
        raise ConfigError(f"method={method.name} is not allowed on env.id={env.id!r}: supervised learning needs the "
                          "digits bandit's labels; use env=digits")
    if method.term == "vtrace" and env.id == "reverse":
        raise ConfigError(f"method={method.name} is not allowed on env.id='reverse': V-trace needs a critic, and the reversal "
                          "task's baseline is its prompt group's mean reward; use another async_ method")
    if not is_own_task(env.id):
        if env.get("rollout_steps") is None:
            raise ConfigError(f"env={env.name} has no env.rollout_steps: the actor-learner loop needs the steps each actor "
                              "collects a batch (set env.rollout_steps=N)")
        _positive("env.rollout_steps", env.rollout_steps, integer=True)
    _choice("actors.backend", actors.backend, ACTOR_BACKENDS)
    _positive("actors.n", actors.n, integer=True)
    _non_negative_int("actors.lag", actors.lag)
    _choice("actors.lag_mode", actors.lag_mode, LAG_MODES)
    for key in ("buggy", "reward_noise", "discovery", "landmines"):
        _unit_interval(f"actors.{key}", actors[key])
    if actors.landmines > 0 and not is_own_task(env.id):
        raise ConfigError(f"actors.landmines={actors.landmines!r} is not allowed on env.id={env.id!r}: landmines replace "
                          "single answers of a one-step task, env=digits or env=reverse; use actors.buggy for whole batches, or 0")
    if actors.injected_prob is not None:
        if not (is_real_number(actors.injected_prob) and 0 < actors.injected_prob <= 1):
            raise ConfigError(f"actors.injected_prob={actors.injected_prob!r} is not allowed: must be null (the actor's "
                              "policy scores its injected answers) or a probability in (0, 1]")
        if actors.landmines == 0 and actors.discovery == 0:
            raise ConfigError(f"actors.injected_prob={actors.injected_prob!r} is not allowed without injected answers: "
                              "set actors.landmines or actors.discovery above 0, or leave it null")
    if actors.discovery > 0 and env.id != "reverse":
        raise ConfigError(f"actors.discovery={actors.discovery!r} is not allowed on env.id={env.id!r}: discovery replaces "
                          "an answer by the correct reversal, on env=reverse only; use 0")
    _choice("actors.exclude_broken", actors.exclude_broken, EXCLUDE_BROKEN)
    if actors.exclude_broken != "none":
        if actors.landmines == 0 and actors.buggy == 0:
            raise ConfigError(f"actors.exclude_broken={actors.exclude_broken!r} is not allowed without broken answers: "
                              "set actors.landmines or actors.buggy above 0, or use none")
        if actors.exclude_broken != "loss" and env.id != "reverse":
            raise ConfigError(f"actors.exclude_broken={actors.exclude_broken!r} is not allowed on env.id={env.id!r}: the "
                              "group-mean baseline is token reversal's (the other tasks learn a critic); use loss or none")
    if actors.bits is not None and not (_is_integer(actors.bits) and 1 <= actors.bits <= MAX_ACTOR_BITS):
        raise ConfigError(f"actors.bits={actors.bits!r} is not allowed: must be null (full precision) or an integer "
                          f"from 1 to {MAX_ACTOR_BITS}")
    _choice("actors.asynchronous", actors.asynchronous, (True, False))
    if actors.asynchronous and actors.backend == "inline":
        raise ConfigError("actors.asynchronous=true is not allowed with actors.backend=inline: asynchronous actors run "
                          "apart; use actors.backend=process or ray")
    if actors.backend == "ray":
        require("ray", "actors.backend=ray")


# The actors' options that change what the actor-learner loop computes, and their defaults (conf/config.yaml).
ACTOR_DEFAULTS = {"backend": "inline", "n": 1, "lag": 0, "buggy": 0.0, "reward_noise": 0.0, "discovery": 0.0, "landmines": 0.0,
                  "injected_prob": None, "bits": None, "asynchronous": False, "exclude_broken": "none"}


def _check_no_actor_options(cfg) -> None:
    """Another family's run takes none of the actor-learner loop's options (rather than ignoring them)."""
    actors = cfg.get("actors") or {}
    for key, default in ACTOR_DEFAULTS.items():
        value = actors.get(key, default)
        if not _same(value, default) and not (is_real_number(value) and is_real_number(default) and value == default):
            raise ConfigError(f"actors.{key}={value!r} is not allowed with method={cfg.method.name}: the actors.* options belong "
                              "to the actor-learner loop (method=async_dg, async_pg, ...)")
    if cfg.get("updates") is not None:
        raise ConfigError(f"updates={cfg.updates!r} is not allowed with method={cfg.method.name}: a budget in learner updates "
                          "belongs to the actor-learner loop; use episodes=N or env_steps=N")


def _check_ppo(method: DictConfig) -> None:
    for key in ("rollout_steps", "epochs", "minibatch_size"):
        _positive(f"method.{key}", method[key], integer=True)
    if method.minibatch_size > method.rollout_steps:
        raise ConfigError(
            f"method.minibatch_size={method.minibatch_size!r} is not allowed: must be at most method.rollout_steps ({method.rollout_steps})"
        )
    for key in ("lr", "clip_epsilon", "max_grad_norm"):
        _positive(f"method.{key}", method[key])
    for key in ("critic_coef", "entropy_coef"):
        if not (is_real_number(method[key]) and math.isfinite(method[key]) and method[key] >= 0):
            raise ConfigError(f"method.{key}={method[key]!r} is not allowed: must be a finite number >= 0")
    _unit_interval("method.gae_lambda", method.gae_lambda)
    _choice("method.anneal_lr", method.anneal_lr, (True, False))
    _choice("method.normalize_advantage", method.normalize_advantage, (True, False))
    _choice("method.loss_critic_type", method.loss_critic_type, ("l1", "l2", "smooth_l1"))


def _check_continuous(cfg: DictConfig, task: dict) -> None:
    """What a continuous (Box) task allows: policy-gradient methods with bounded actions."""
    method, env_id = cfg.method, cfg.env.id
    if method.family == "dqn":
        raise ConfigError(
            f"method={method.name} is not allowed on env.id={env_id!r}: its actions are continuous and "
            f"{method.family} needs discrete ones; use a policy-gradient method (dpg, reinforce, ppo)"
        )
    if method.family == "ppo":
        return
    if method.family == "actor_learner":
        if not all(math.isfinite(x) for x in (*task["action_low"], *task["action_high"])):
            raise ConfigError(f"env.id={env_id!r} is not allowed: its action bounds are not finite (the policy maps onto them)")
        return
    if method.family == "ppo_pg":
        if method.entropy_coef > 0:
            raise ConfigError(
                f"method.entropy_coef={method.entropy_coef!r} is not allowed with method={method.name} on env.id={env_id!r}: "
                "the tanh-Gaussian policy has no closed-form entropy; use 0"
            )
        return
    if method.entropy_bonus != "none":
        raise ConfigError(
            f"method.entropy_bonus={method.entropy_bonus!r} is not allowed on env.id={env_id!r}: the tanh-Gaussian "
            "policy has no closed-form entropy; use none"
        )
    if not all(math.isfinite(x) for x in (*task["action_low"], *task["action_high"])):
        raise ConfigError(f"env.id={env_id!r} is not allowed: its action bounds are not finite (the policy maps onto them)")


def surprisal_clip(method: DictConfig, task: dict) -> float | None:
    """``method.surprisal_clip`` as the loss takes it: ``auto`` is 10 on continuous tasks
    (the paper's practice: a density above 1 gives a negative surprisal) and none on discrete ones."""
    if method.surprisal_clip == "auto":
        return CONTINUOUS_SURPRISAL_CLIP if task["action_size"] is not None else None
    return None if method.surprisal_clip is None else float(method.surprisal_clip)


# Options that do not change what a run computes: a resumed run may differ from its checkpoint's
# config in these (conf/config.yaml's hydra.job.config.override_dirname.exclude_keys, but Hydra's own).
UNCOMPUTED_KEYS = ("resume", "progress", "threads", "logger", "checkpoint_every", "population.size",
                   "population.group", "population.manifest", "actors.ray_address")
