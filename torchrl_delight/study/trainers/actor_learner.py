"""The actor-learner loop (``family: actor_learner``, ``method=async_*``): actors apart from the learner.

The actors act with their own copy of the policy, which changes only when the learner
pushes weights; the learner trains on each batch once, as it arrives::

    for each update:
        for each actor:   push the weights of D updates ago (quantised, perhaps broken)   # frictions
        batch = actors.collect()                                       # [actors, ..., T]
        batch = reward_noise(batch)                                    # on arrival
        loss = actor_term(method) + critic_loss                        # one gradient step
        log: version lag, staleness, losses, the gate's diagnostics, the task's metric

Every transition carries the behaviour log-probability and the learner version of the
weights that produced it (``action_log_prob``, ``policy_version``). The methods share the
critic, the optimiser, the batch and the advantage estimator (GAE on the learner's critic;
on token reversal, the prompt group's mean reward) and differ in the actor term alone
(:mod:`torchrl_delight.study.trainers.actor_terms`). One run a process: the networks are
TorchRL's plain ``MLP`` (or the reversal transformer), not the population's stacked ones.
"""

from __future__ import annotations

import contextlib
import copy
import functools
import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np
import torch
from omegaconf import DictConfig, OmegaConf
from tensordict import TensorDict, TensorDictBase
from tensordict.nn import AddStateIndependentNormalScale, TensorDictModule, TensorDictModuleBase, TensorDictSequential
from torch import nn
from torchrl.envs import TransformedEnv
from torchrl.envs.utils import ExplorationType, exploration_type
from torchrl.modules import MLP, ProbabilisticActor, TanhNormal
from torchrl.objectives.utils import distance_loss

from torchrl_delight.gate import gate_diagnostics, masked_mean
from torchrl_delight.study.actors.backends import make_actors
from torchrl_delight.study.actors.frictions import Breakage, BuggyActor, InjectedAnswers, RewardNoise, WeightHistory, quantise
from torchrl_delight.study.config import ConfigError, surprisal_clip
from torchrl_delight.study.envs import describe_env
from torchrl_delight.study.envs.digits import DigitsBandit
from torchrl_delight.study.envs.reversal import TokenReversal
from torchrl_delight.study.envs.tasks import check_task_params, task_params
from torchrl_delight.study.runlog import CHECKPOINT_FILE, INJECTED_COLUMNS, INJECTED_FLAGS
from torchrl_delight.study.trainers.actor_terms import (
    delight_term, importance_ratio, importance_term, kondo_term, ppo_term, supervised_term, vtrace_advantage,
)
from torchrl_delight.study.trainers.checkpoints import load_checkpoint
from torchrl_delight.study.trainers.harness import Harness
from torchrl_delight.study.trainers.losses import gae_advantages

# What metrics.csv holds beside the base columns (one row per learner update).
COLUMNS = [
    "loss_actor", "loss_critic", "version_lag_mean", "version_lag_max", "staleness_mean", "staleness_max",
    "importance_ratio_mean", "importance_ratio_max", "broken_fraction", "noised_fraction", "discovered_fraction",
    "greedy_error", "backward_fraction",
    *INJECTED_COLUMNS,
]
# The loop's stream of the seeds it pushes to the actors (sampling, injected answers) starts from seed + this.
DRAW_SEED_OFFSET = 6_571
LOG_PROB_KEY, VERSION_KEY = "action_log_prob", "policy_version"


# --- The task: networks, environments and the learner's view of a batch -------------------------------------------


def mixed_seed(seed: int, index: int) -> int:
    """A seed for item ``index`` of the stream seeded with ``seed`` (independent of the items before it)."""
    return int(np.random.SeedSequence([int(seed), int(index)]).generate_state(1)[0])


class BatchSeeded:
    """An own task's env (one step an episode) whose ``j``-th reset draws from ``mixed_seed(seed, j)``, counting
    from ``first_reset``: each batch's draws depend on the env's seed and the batch's index alone, so actors
    made afresh on resume at update ``v`` (``first_reset=v``) draw what the uninterrupted run's drew."""

    def __init__(self, *args, first_reset: int = 0, **kwargs):
        self._base_seed, self._resets = None, int(first_reset)
        super().__init__(*args, **kwargs)

    def _set_seed(self, seed):
        self._base_seed = seed
        super()._set_seed(seed)

    def _reset(self, tensordict=None, **kwargs):
        if self._base_seed is not None:
            super()._set_seed(mixed_seed(self._base_seed, self._resets))
        self._resets += 1
        return super()._reset(tensordict, **kwargs)


class BatchSeededDigits(BatchSeeded, DigitsBandit):
    """:class:`~torchrl_delight.study.envs.digits.DigitsBandit`, each batch's images drawn from its own seed."""


class BatchSeededReversal(BatchSeeded, TokenReversal):
    """:class:`~torchrl_delight.study.envs.reversal.TokenReversal`, each batch's prompts drawn from its own seed."""


def make_own_task_env(env_id: str, first_reset: int = 0, **params):
    """The digits bandit or token reversal, :class:`BatchSeeded`, made where an actor runs."""
    env_class = BatchSeededDigits if env_id == "digits" else BatchSeededReversal
    return env_class(first_reset=first_reset, **check_task_params(env_id, **params))


class OffsetSeeded(TransformedEnv):
    """An env seeded with ``mixed_seed(seed, offset)`` where it is given ``seed`` (``offset=0``: ``seed`` itself)."""

    def __init__(self, env, transform=None, offset: int = 0):
        super().__init__(env, transform)
        self.offset = int(offset)

    def set_seed(self, seed=None, static_seed=False):
        if seed is not None and self.offset:
            seed = mixed_seed(seed, self.offset)
        return super().set_seed(seed, static_seed)


def make_control_env(env_id: str, first_reset: int = 0):
    """A Gymnasium task as a TorchRL env (integer actions for a discrete one; float64 observations, as the
    DeepMind Control Suite's, in float32), made where an actor runs. Actors made afresh on resume at update
    ``v`` (``first_reset=v``) seed their envs with ``mixed_seed(seed, v)``: new episodes, not the run's first ones."""
    import torchrl_delight.study.envs  # noqa: F401  (registers the DeepMind Control Suite's ids)
    from torchrl.envs import DoubleToFloat, GymEnv

    env = GymEnv(env_id, categorical_action_encoding=True)
    doubles = [key for key, spec in env.observation_spec.items(True, True) if spec.dtype == torch.float64]
    return OffsetSeeded(env, DoubleToFloat(in_keys=doubles) if doubles else None, offset=first_reset)


def mlp(n_in: int, n_out: int, hidden: int) -> MLP:
    """The study's Linear-ReLU-Linear network, as TorchRL's ``MLP`` (one run: no member dimension)."""
    return MLP(in_features=n_in, out_features=n_out, num_cells=[hidden], activation_class=nn.ReLU)


def distribution_log_prob(policy, tensordict: TensorDictBase, action: torch.Tensor) -> torch.Tensor:
    """``log pi(action|s)`` of a TorchRL probabilistic actor, with its gradient."""
    return policy.get_dist(tensordict).log_prob(action)


class RescoredActor(TensorDictModuleBase):
    """A TorchRL probabilistic actor that records ``action_log_prob`` as its distribution's ``log_prob`` of the
    action as stored: the learner's own computation, so an importance ratio at lag 0 is 1.

    Why: ``TanhNormal`` records the log-probability of its pre-tanh draw, which an action at its safe tanh's clamp
    (within about 1e-6 of the bound, where every draw beyond maps to one float32 action) no longer carries;
    recomputed from such an action it differs (by up to 0.7 nats a step on cheetah-run), and the ratio of a
    fresh action would not be 1.

    Sampling (``ExplorationType.RANDOM``, as a collector acts), :meth:`draw` builds the distribution once and
    draws from it as the actor's own forward does (``rsample``): the same actions and log-probabilities bitwise
    as :meth:`forward_then_rescore`, which any other exploration type runs, with one distribution fewer a step
    (``benchmarks/acting_draw.py`` times both).
    """

    def __init__(self, actor: ProbabilisticActor, action_key: str = "action", log_prob_key: str = LOG_PROB_KEY):
        super().__init__()
        self.actor, self.action_key, self.log_prob_key = actor, action_key, log_prob_key
        self.in_keys = list(actor.in_keys)
        self.out_keys = [*actor.out_keys, *([] if log_prob_key in actor.out_keys else [log_prob_key])]

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        if exploration_type() is ExplorationType.RANDOM:
            return self.draw(tensordict)
        return self.forward_then_rescore(tensordict)

    def forward_then_rescore(self, tensordict: TensorDictBase) -> TensorDictBase:
        """The actor's own forward, then the stored action scored by a distribution built afresh."""
        tensordict = self.actor(tensordict)
        with torch.no_grad():  # from the parameters the actor wrote (loc, scale): no second pass of its network
            log_prob = self.actor.build_dist_from_params(tensordict).log_prob(tensordict.get(self.action_key))
        tensordict.set(self.log_prob_key, log_prob)
        return tensordict

    def draw(self, tensordict: TensorDictBase) -> TensorDictBase:
        """A random action, as :meth:`forward_then_rescore` draws it, from one distribution."""
        tensordict = self.actor.get_dist_params(tensordict)
        dist = self.actor.build_dist_from_params(tensordict)
        action = dist.rsample()
        tensordict.set(self.action_key, action)
        with torch.no_grad():  # TanhNormal's transforms cache nothing (cache_size=0): the stored action is inverted
            tensordict.set(self.log_prob_key, dist.log_prob(action))
        return tensordict

    def get_dist(self, tensordict: TensorDictBase):
        return self.actor.get_dist(tensordict)


@dataclass
class Task:
    """What the loop needs of a task.

    ``policy`` is the learner's (a TensorDictModule writing ``action`` and ``action_log_prob``),
    ``critic`` maps an observation to ``V(s)`` (None: the group-mean baseline), ``log_prob(batch,
    action)`` is the learner's log-probability of ``action`` in ``batch``'s states (a step's, or a
    token's: ``[..., H]``), ``landmine`` a broken actor's action, ``evaluate()`` the task's greedy
    error (None on control tasks, whose metric is the episode return).
    """

    make_env: Callable  # make_env(first_reset=v): an env for actors made at learner update v
    policy: nn.Module
    critic: nn.Module | None
    observation_key: str
    log_prob: Callable
    landmine: torch.Tensor
    frames_per_batch: int
    evaluate: Callable[[], float] | None = None
    tokens: bool = False
    episodic: bool = True  # episodes span steps (control): their returns are tracked across batches


def make_task(cfg: DictConfig, info: dict) -> Task:
    env = cfg.env
    if env.id == "reverse":
        return _reversal_task(cfg, info)
    observation_size = info["observation_size"]
    critic = mlp(observation_size, 1, env.hidden)
    if info["n_actions"] is not None:
        logits = TensorDictModule(mlp(observation_size, info["n_actions"], env.hidden), ["observation"], ["logits"])
        policy = ProbabilisticActor(logits, in_keys=["logits"], out_keys=["action"],
                                    distribution_class=torch.distributions.Categorical, return_log_prob=True)
        landmine = torch.tensor(0)
    else:  # a tanh-Gaussian onto the task's bounds, a state-independent scale, the mean bounded to +-5 (tanh_loc)
        size = info["action_size"]
        mean = TensorDictModule(mlp(observation_size, size, env.hidden), ["observation"], ["loc"])
        scale = TensorDictModule(AddStateIndependentNormalScale(size), ["loc"], ["loc", "scale"])
        low, high = torch.tensor(info["action_low"]), torch.tensor(info["action_high"])
        policy = RescoredActor(ProbabilisticActor(  # its own log-probability is not kept: RescoredActor writes it
            TensorDictSequential(mean, scale), in_keys=["loc", "scale"], out_keys=["action"], distribution_class=TanhNormal,
            distribution_kwargs={"low": low, "high": high, "tanh_loc": True}))
        landmine = torch.zeros(size)
    if env.id == "digits":
        from torchrl_delight.study.envs.digits import greedy_error

        logits_net = policy.module[0].module if info["n_actions"] is not None else None
        return Task(functools.partial(make_own_task_env, "digits", **task_params(env)), policy, critic, "observation",
                    functools.partial(distribution_log_prob, policy), landmine, info["batch_size"],
                    evaluate=lambda: greedy_error(logits_net), episodic=False)
    return Task(functools.partial(make_control_env, env.id), policy, critic, "observation",
                functools.partial(distribution_log_prob, policy), landmine, int(env.rollout_steps))


def task_parameters(task: Task) -> list[nn.Parameter]:
    """The learner's parameters, the policy's then the critic's where the task has one: a checkpoint's order."""
    return [p for network in (task.policy, task.critic) if network is not None for p in network.parameters()]


def _trained_state(run_dir: Path) -> tuple[DictConfig, dict]:
    state = load_checkpoint(run_dir)
    if state is None:
        raise ConfigError(f"{run_dir} has no {CHECKPOINT_FILE}: train the run (checkpoint_every above 0) or name another")
    cfg = OmegaConf.create(json.loads(state["config"]))
    if cfg.method.get("family") != "actor_learner":
        raise ConfigError(f"{run_dir} is a method={cfg.method.name} run: name an actor-learner run (method=async_*)")
    return cfg, state


def trained_config(run_dir: Path) -> DictConfig:
    """An actor-learner run's config, as its checkpoint holds it; a run without one, or of another loop, is refused
    in one line (before anything is built)."""
    return _trained_state(run_dir)[0]


def trained_task(run_dir: Path, check: Callable[[DictConfig], None] | None = None) -> tuple[DictConfig, Task]:
    """An actor-learner run's config and task, the learner's weights those of the run's checkpoint (its last, at the
    end of a finished run); refused as :func:`trained_config` refuses, and by ``check(cfg)`` (the caller's own
    refusal) before the task is built."""
    cfg, state = _trained_state(run_dir)
    if check is not None:
        check(cfg)
    task = make_task(cfg, describe_env(cfg.env))
    with torch.no_grad():
        for param, value in zip(task_parameters(task), state["member"]["params"], strict=True):
            param.copy_(value)
    return cfg, task


def answer_log_prob(model, prompt: torch.Tensor, answer: torch.Tensor) -> torch.Tensor:
    """Each answer token's ``log pi`` under the reversal transformer (teacher-forced, one pass), shaped like ``answer``."""
    length = answer.shape[-1]
    flat = answer.reshape(-1, length)
    logits = model.logits(prompt.reshape(-1, length), flat)
    return logits.log_softmax(-1).gather(-1, flat.unsqueeze(-1)).squeeze(-1).reshape(answer.shape)


class ReversalPolicy(TensorDictModuleBase):
    """The reversal transformer's TorchRL actor (``prompt`` -> ``action``, per-token ``action_log_prob``), which
    also scores a given answer (``log_prob_of``: what a broken or discovering actor records)."""

    def __init__(self, model):
        super().__init__()
        from torchrl_delight.study.transformer import reversal_actor

        self.actor = reversal_actor(model)
        self.in_keys, self.out_keys = list(self.actor.in_keys), list(self.actor.out_keys)

    @property
    def model(self):
        return self.actor.module.model

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        return self.actor(tensordict)

    def log_prob_of(self, tensordict: TensorDictBase, answer: torch.Tensor) -> torch.Tensor:
        return answer_log_prob(self.model, tensordict.get("prompt"), answer)


def _reversal_task(cfg: DictConfig, info: dict) -> Task:
    from torchrl_delight.study.envs.reversal import greedy_error
    from torchrl_delight.study.transformer import ReversalTransformer

    env = cfg.env
    model = ReversalTransformer(length=env.length, vocab=env.vocab, d_model=env.hidden, layers=env.layers,
                                heads=env.heads, ff=env.ff, seed=int(cfg.seed))
    policy = ReversalPolicy(model)
    return Task(functools.partial(make_own_task_env, "reverse", **task_params(env)), policy, None, "prompt",
                lambda batch, answer: answer_log_prob(model, batch.get("prompt"), answer),
                torch.zeros(env.length, dtype=torch.int64), info["batch_size"],
                evaluate=lambda: greedy_error(model, env.length, env.vocab), tokens=True, episodic=False)


# --- The learner -------------------------------------------------------------------------------------------------------


def group_advantage(reward: torch.Tensor, group: torch.Tensor, counted: torch.Tensor | None = None) -> torch.Tensor:
    """``r - mean(r over its group)``: each answer's reward less its prompt group's mean (``group`` ids, any shape of
    ``reward``'s leading dims); with ``counted`` (a mask like ``group``), the mean over the group's counted answers
    alone (0 for a group with none)."""
    flat_reward, ids = reward.reshape(-1), group.reshape(-1)
    _, inverse = torch.unique(ids, return_inverse=True)
    kept = torch.ones_like(flat_reward) if counted is None else counted.reshape(-1).to(reward.dtype)
    size = int(inverse.max()) + 1
    sums = torch.zeros(size, dtype=reward.dtype).index_add_(0, inverse, flat_reward * kept)
    counts = torch.zeros(size, dtype=reward.dtype).index_add_(0, inverse, kept).clamp_min(1)
    return (flat_reward - (sums / counts)[inverse]).reshape(reward.shape)


@dataclass
class Losses:
    """One update's losses (with their graphs) and its diagnostics (floats)."""

    actor: torch.Tensor
    critic: torch.Tensor
    diagnostics: dict


def injected_diagnostics(flat: TensorDictBase, advantage: torch.Tensor, weight: torch.Tensor | None) -> dict:
    """Over the batch's injected terms, those of a broken actor or a landmine (``broken``) and the discovered
    answers (``discovered``): the mean advantage and, for a gated term, the mean gate weight ``w`` and the mean push
    each way, ``max(w A, 0)`` (towards the injected answer) and ``max(-w A, 0)`` (away from it); NaN where there are
    none. What the gate does with a friction's own samples, which the batch-wide ``gate_mean`` dilutes: a gate that
    keeps the injected terms of positive advantage and drops the others leaves the push towards them standing."""
    advantage = advantage.detach()
    columns = {"advantage": advantage}
    if weight is not None:
        push = weight.detach() * advantage
        columns.update(gate=weight.detach(), push_toward=push.clamp_min(0), push_away=(-push).clamp_min(0))
    values = torch.stack(list(columns.values()))
    out = {}
    for flag in INJECTED_FLAGS:
        mask = flat.get(flag, None)
        if mask is None or not bool(mask.any()):
            means = [math.nan] * len(columns)
        else:  # one reduction for every statistic: a flag per answer covers its tokens
            mask = mask.reshape(*mask.shape, *(1,) * (advantage.ndim - mask.ndim))
            means = masked_mean(values, mask, group_dims=1).tolist()
        out.update({f"{stat}_mean_{flag}": mean for stat, mean in zip(columns, means)})
    return out


def learner_losses(task: Task, method: DictConfig, batch: TensorDictBase, version: int, gamma: float,
                   eta: float, clip: float | None, exclude_broken: str = "none") -> Losses:
    """The learner's losses on ``batch`` (``[actors, ..., T]``, time last) at learner version ``version``.

    The critic's loss, the advantage and the batch are the same for every method; only the
    actor term depends on ``method.term``. ``exclude_broken`` (``actors.exclude_broken``), a diagnostic
    that tells the learner which answers are broken: ``baseline`` leaves them out of the group mean,
    ``loss`` zeroes their advantage (no term, the mean's denominator unchanged), ``both`` does both.
    """
    flat = batch.reshape(-1, batch.shape[-1])  # [N, T]: each row one actor's (or one env row's) trajectory
    action, behaviour = flat.get("action"), flat.get(LOG_PROB_KEY)
    kondo = method.term == "delight" and method.gate == "kondo"
    with torch.no_grad() if kondo else contextlib.nullcontext():  # Kondo: this pass only scores delight
        log_prob = task.log_prob(flat, action)  # [N, T] (a token's: [N, T, H])
    reward = flat.get(("next", "reward"))
    done, terminated = flat.get(("next", "done")), flat.get(("next", "terminated"))
    if task.critic is not None:
        value = task.critic(flat.get(task.observation_key))
        with torch.no_grad():
            next_value = task.critic(flat.get(("next", task.observation_key)))
        advantage, target = gae_advantages(reward, value.detach(), next_value, done, terminated,
                                           torch.tensor(gamma), torch.tensor(float(method.gae_lambda)))
        loss_critic = distance_loss(target, value, loss_function="l2").mean()
    else:
        counted = ~flat.get("broken") if exclude_broken in ("baseline", "both") else None
        advantage = group_advantage(reward, flat.get("actor") * (1 + int(flat.get("group").max())) + flat.get("group"),
                                    counted)
        loss_critic = torch.zeros(())
    advantage = advantage.squeeze(-1)
    if exclude_broken in ("loss", "both"):
        advantage = advantage.masked_fill(flat.get("broken"), 0.0)
    if task.tokens:  # one advantage per answer, over its tokens
        advantage = advantage.unsqueeze(-1).expand_as(log_prob)
    term, diagnostics = method.term, {}
    if kondo:  # the gradient pass: the learner's log pi of the kept steps alone
        steps, step_actions = flat.reshape(-1), action.reshape(-1, *action.shape[2:])
        loss, parts = kondo_term(log_prob, advantage, lambda index: task.log_prob(steps[index], step_actions[index]),
                                 keep_fraction=method.get("keep_fraction"), price=method.get("price"), surprisal_clip=clip)
        stats = gate_diagnostics(parts["weight"], parts["delight"], parts["surprisal"])
        diagnostics = {key: value.item() for key, value in stats.items()}
        diagnostics["backward_fraction"] = parts["backward_fraction"].item()
    elif term == "delight":
        loss, parts = delight_term(log_prob, advantage, eta=eta, gate=method.gate, threshold=float(method.threshold),
                                   surprisal_clip=clip)
        stats = gate_diagnostics(parts["weight"], parts["delight"], parts["surprisal"])
        diagnostics = {key: value.item() for key, value in stats.items()}
    elif term == "importance":
        loss = importance_term(log_prob, behaviour, advantage, cap=None if method.is_cap is None else float(method.is_cap))
    elif term == "ppo":
        loss = ppo_term(log_prob, behaviour, advantage, clip_epsilon=float(method.clip_epsilon))
    elif term == "vtrace":
        vtrace, _ = vtrace_advantage(log_prob.unsqueeze(-1), behaviour.unsqueeze(-1), value, next_value, reward, done,
                                     terminated, gamma, float(method.rho_bar), float(method.c_bar))
        loss = -vtrace.squeeze(-1) * log_prob
    else:  # supervised: cross-entropy on the label
        loss = supervised_term(task.log_prob(flat, flat.get("label")))
    diagnostics.setdefault("backward_fraction", 1.0)  # every term but the Kondo gate's: a backward on every step
    diagnostics.update(injected_diagnostics(flat, advantage, parts["weight"] if term == "delight" else None))
    stale = (log_prob.detach() - behaviour).abs()
    lag = (version - flat.get(VERSION_KEY)).to(torch.float64)
    ratio = importance_ratio(log_prob, behaviour)
    diagnostics.update(
        staleness_mean=stale.mean().item(), staleness_max=stale.max().item(),
        version_lag_mean=lag.mean().item(), version_lag_max=lag.max().item(),
        importance_ratio_mean=ratio.mean().item(), importance_ratio_max=ratio.max().item(),
    )
    return Losses(loss.mean(), loss_critic, diagnostics)


# --- The loop's state and its pieces -----------------------------------------------------------------------------------


class SoloAdam:
    """``torch.optim.Adam`` as the harness checkpoints an optimizer (member 0's state: a solo run's)."""

    def __init__(self, groups):
        self.adam = torch.optim.Adam([{"params": list(params), "lr": float(lr)} for params, lr in groups])

    @property
    def param_groups(self):
        return self.adam.param_groups

    def member_state(self, k: int) -> dict:
        return self.adam.state_dict()

    def load_member_state(self, k: int, state: dict) -> None:
        self.adam.load_state_dict(state)


class Episodes:
    """Each environment's return so far, across batches; the returns of the episodes a batch ends.

    An environment is an actor's (or a row of an actor's batched env): a batch from asynchronous
    actors holds one actor's rows, whichever is ready, so rows are matched by their ``actor`` index.
    """

    def __init__(self, actors: int):
        self.actors = actors
        self.running: torch.Tensor | None = None

    def update(self, reward: torch.Tensor, done: torch.Tensor, actor: torch.Tensor, rows_per_actor: int) -> list[float]:
        """``reward``, ``done``: ``[N, T]``, ``actor``: ``[N]``; returns the finished episodes' returns."""
        if self.running is None:
            self.running = torch.zeros(self.actors * rows_per_actor, dtype=torch.float64)
        rows = actor * rows_per_actor + torch.arange(reward.shape[0]) % rows_per_actor
        finished = []
        for t in range(reward.shape[1]):
            self.running[rows] += reward[:, t].to(torch.float64)
            ended = rows[done[:, t]]
            finished += self.running[ended].tolist()
            self.running[ended] = 0
        return finished


class LoopState:
    """The learner-side state of the loop that a checkpoint holds beside the networks and the optimizer: the
    version, the weight history, the frictions' streams and the stream of seeds pushed to the actors.

    The actors hold nothing a checkpoint needs: their sampling restarts from a pushed seed each batch,
    and on resume they are made afresh with envs whose draws are indexed by the update (one-step tasks:
    exactly the uninterrupted run's; control tasks: new episodes, the ones in progress dropped).
    """

    def __init__(self, cfg: DictConfig):
        a = cfg.actors
        self.version = 0
        self.history = WeightHistory(int(a.lag), a.lag_mode, seed=int(cfg.seed))
        self.breakage = Breakage(float(a.buggy), seed=int(cfg.seed))
        self.noise = RewardNoise(float(a.reward_noise), seed=int(cfg.seed))
        self.draws = torch.Generator().manual_seed(int(cfg.seed) + DRAW_SEED_OFFSET)

    def draw_seed(self) -> int:
        return int(torch.randint(0, 2**62, (), generator=self.draws))

    def member_state(self, k: int) -> dict:
        return {"version": self.version, "history": self.history.state_dict(), "breakage": self.breakage.state_dict(),
                "noise": self.noise.state_dict(), "draws": self.draws.get_state()}

    def load_member_state(self, k: int, state: dict) -> None:
        self.version = int(state["version"])
        self.history.load_state_dict(state["history"])
        self.breakage.load_state_dict(state["breakage"])
        self.noise.load_state_dict(state["noise"])
        self.draws.set_state(state["draws"])


def acting_policy(task: Task, discovery: float = 0.0, landmines: float = 0.0, injected_prob: float | None = None) -> BuggyActor:
    """The actors' policy: the learner's, copied, that can be broken (and, on one-step tasks, has single
    answers replaced: by the correct one on reversal, by the landmine; recorded with the policy's
    log-probability, or ``injected_prob``'s)."""
    policy = copy.deepcopy(task.policy)
    if discovery > 0 or landmines > 0:
        policy = InjectedAnswers(policy, discovery, landmines, task.landmine, injected_prob=injected_prob)
    return BuggyActor(policy, task.landmine)


def pushed_weights(template: TensorDictBase, weights: TensorDictBase, bits, broken: bool, sampling_seed: int,
                   draw_seed: int | None) -> TensorDictBase:
    """The acting policy's weights (``template``'s structure): the learner's ``weights`` (quantised to
    ``bits``), the broken flag, the seed its sampling restarts from and, where it injects answers, the seed of its draws."""
    pushed = template.clone()
    network = ("policy", "policy") if draw_seed is not None else ("policy",)
    pushed.set(network, quantise(weights, bits))
    pushed.set("broken", torch.tensor(broken))
    pushed.set("sampling_seed", torch.tensor(sampling_seed, dtype=torch.int64))
    if draw_seed is not None:
        pushed.set(("policy", "draw_seed"), torch.tensor(draw_seed, dtype=torch.int64))
    return pushed


@dataclass
class Row:
    """One update's row as the run book logs an episode's: env steps, and the return that row reports."""

    length: int
    true_return: float
    shaped_return: float


def train_actor_learner(cfgs: list[DictConfig], run_dirs: list[Path], tensorboards=None) -> list[dict]:
    """The actor-learner loop for one run (``family: actor_learner``: one run a process)."""
    if len(cfgs) != 1:
        raise ValueError(f"the actor-learner loop trains one run a process, not {len(cfgs)}: use population.size=1")
    harness = Harness(cfgs, run_dirs, tensorboards)  # threads and seeds first
    (cfg,) = cfgs
    method, a = cfg.method, cfg.actors
    info = describe_env(cfg.env)
    task = make_task(cfg, info)
    clip = surprisal_clip(method, info) if method.term == "delight" else None
    params = task_parameters(task)
    groups = [(task.policy.parameters(), cfg.env.lr_policy)]
    if task.critic is not None:
        groups.append((task.critic.parameters(), cfg.env.lr_value))
    optimizer = SoloAdam(groups)

    acting = acting_policy(task, float(a.discovery), float(a.landmines),
                           None if a.injected_prob is None else float(a.injected_prob))
    injects = isinstance(acting.policy, InjectedAnswers)  # then its draws follow a pushed seed
    template = TensorDict.from_module(acting).detach().clone()
    state = LoopState(cfg)
    # Each parameter as a [1, ...] view: the harness checkpoints member 0's slice, a solo run's whole tensor.
    books = harness.open(COLUMNS, [p.unsqueeze(0) for p in params], optimizer, loop=state)
    book = books[0]
    if state.version == 0:
        state.history.record(0, TensorDict.from_module(task.policy))
    actors = make_actors(a.backend, functools.partial(task.make_env, first_reset=state.version), acting,
                         actors=int(a.n), frames_per_batch=task.frames_per_batch, seed=int(cfg.seed),
                         asynchronous=bool(a.asynchronous), ray_address=a.ray_address)
    episodes = Episodes(int(a.n))
    eval_every = int(method.eval_every)
    bits = None if a.bits is None else int(a.bits)

    for _ in harness.iterations():
        for i in range(actors.n):  # each actor its own lag draw, its own breakage draw, its own seeds
            version, weights = state.history.acting()
            broken, sampling = state.breakage.draw(), state.draw_seed()
            injection = state.draw_seed() if injects else None
            actors.push(pushed_weights(template, weights, bits, broken, sampling, injection), version, actor=i)
        batch = state.noise(actors.collect())
        losses = learner_losses(task, method, batch, state.version, float(cfg.env.gamma), float(cfg.eta), clip,
                                a.exclude_broken)
        optimizer.adam.zero_grad(set_to_none=True)
        (losses.actor + losses.critic).backward()
        if method.max_grad_norm is not None:
            nn.utils.clip_grad_norm_(params, float(method.max_grad_norm))
        optimizer.adam.step()
        state.version += 1
        state.history.record(state.version, TensorDict.from_module(task.policy))

        clean = batch.get(("next", "clean_reward"))
        diagnostics = {
            **losses.diagnostics, "loss_actor": losses.actor.item(), "loss_critic": losses.critic.item(),
            "broken_fraction": batch.get("broken").float().mean().item(),
            "noised_fraction": batch.get(("next", "noised")).float().mean().item(),
            "discovered_fraction": batch.get("discovered").float().mean().item() if "discovered" in batch.keys() else 0.0,
            "greedy_error": math.nan,
        }
        if task.evaluate is not None and (state.version % eval_every == 0 or book.episode + 1 >= (book.total_episodes or 0)):
            diagnostics["greedy_error"] = task.evaluate()
        if task.episodic:
            flat = batch.reshape(-1, batch.shape[-1])
            finished = episodes.update(flat.get(("next", "clean_reward")).squeeze(-1), flat.get(("next", "done")).squeeze(-1),
                                             flat.get("actor")[:, 0], flat.shape[0] // batch.shape[0])
            episode_return = sum(finished) / len(finished) if finished else math.nan
        else:  # a bandit's or a sequence task's episode is one step: the batch's mean reward
            episode_return = clean.mean().item()
        book.log_episode(Row(batch.numel(), episode_return, episode_return), diagnostics)
    return harness.finish(_Closing(actors))


class _Closing:
    """The actors as the harness closes a collector."""

    def __init__(self, actors):
        self.actors = actors

    def close(self) -> None:
        self.actors.shutdown()


__all__ = ["COLUMNS", "Task", "group_advantage", "injected_diagnostics", "learner_losses", "make_task", "task_parameters",
           "train_actor_learner", "trained_config", "trained_task"]
