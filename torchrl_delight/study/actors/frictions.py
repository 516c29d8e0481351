"""The frictions of the actor-learner loop, each a small piece that the loop composes.

Osband (2026), "Delightful Distributed Policy Gradient", trains a learner on data from
actors that are stale, buggy or noisy. Each friction here is off by default and does one
thing, decided where it belongs:

- :class:`WeightHistory` (learner side): the learner's weights of its last ``lag``
  updates; the actors act with the weights of ``D`` updates ago, ``D`` fixed or drawn
  uniformly from ``[0, lag]`` for each actor's batch.
- :func:`quantise` (learner side, before a push): the weights an actor gets, at ``bits`` bits.
- :class:`BuggyActor` (actor side): a policy wrapper with a ``broken`` buffer that is pushed
  with the weights; a broken actor emits the landmine action (all zeros) and records the
  log-probability its own policy gives that action.
- :class:`InjectedAnswers` (actor side, the one-step tasks): each answer, independently, replaced
  by the correct one (``discovery``: the reversal task's rare success) or by the landmine
  (``landmines``: a bug that hits single answers, as egg's injected answers do), recorded with
  the log-probability the actor's policy gives it, or with a fixed one (``injected_prob``, egg's
  convention).
- :class:`RewardNoise` (learner side, on arrival): with probability ``rate`` a transition's
  reward becomes a fair coin in {0, 1}.

Every random draw comes from a generator of its own, seeded from the run's seed, whose
state a checkpoint holds, so the same command gives the same batches.
"""

from __future__ import annotations

import math

import torch
from tensordict import TensorDict, TensorDictBase
from tensordict.nn import TensorDictModuleBase

LAG_MODES = ("fixed", "uniform")
# Each friction's generator is seeded with the run's seed plus its own offset.
LAG_SEED_OFFSET, BUGGY_SEED_OFFSET, NOISE_SEED_OFFSET, DISCOVERY_SEED_OFFSET = 1_301, 2_609, 3_917, 5_227
# The largest quantisation the loop accepts (a float32 has a 24-bit significand).
MAX_BITS = 16


class WeightHistory:
    """The learner's weights of its last ``lag`` updates, and which of them an actor acts with.

    ``record(version, weights)`` after each learner update (and once for the initial weights,
    version 0); :meth:`acting` then gives the version and the weights an actor gets: those of
    ``D`` updates ago, where ``D`` is ``lag`` (``mode="fixed"``) or drawn uniformly from
    ``[0, lag]`` (``mode="uniform"``, one draw a call, from the history's own generator). Before
    ``D`` updates have been made the actor gets the oldest weights held (the initial ones).

    Examples:
        >>> import torch
        >>> from tensordict import TensorDict
        >>> history = WeightHistory(lag=2)
        >>> for version in range(4):
        ...     history.record(version, TensorDict({"w": torch.tensor(float(version))}))
        >>> version, weights = history.acting()
        >>> version, weights["w"].item()
        (1, 1.0)
    """

    def __init__(self, lag: int, mode: str = "fixed", seed: int = 0):
        if mode not in LAG_MODES:
            raise ValueError(f"mode={mode!r} is not allowed: choose one of {', '.join(LAG_MODES)}")
        if isinstance(lag, bool) or not isinstance(lag, int) or lag < 0:
            raise ValueError(f"lag={lag!r} is not allowed: must be an integer >= 0")
        self.lag, self.mode = lag, mode
        self._generator = torch.Generator().manual_seed(int(seed) + LAG_SEED_OFFSET)
        self._weights: dict[int, TensorDictBase] = {}

    @property
    def latest(self) -> int:
        return max(self._weights)

    def record(self, version: int, weights: TensorDictBase) -> None:
        """Keep ``weights`` (a detached copy) as the learner's weights after update ``version``."""
        self._weights[int(version)] = weights.detach().clone()
        for old in [v for v in self._weights if v < version - self.lag]:
            del self._weights[old]

    def draw_lag(self) -> int:
        if self.mode == "fixed" or self.lag == 0:
            return self.lag
        return int(torch.randint(0, self.lag + 1, (), generator=self._generator))

    def version_for(self, lag: int) -> int:
        """The version ``lag`` updates before the latest, or the oldest held."""
        return max(self.latest - lag, min(self._weights))

    def acting(self) -> tuple[int, TensorDictBase]:
        """The version and weights an actor acts with for its next batch (one lag drawn)."""
        version = self.version_for(self.draw_lag())
        return version, self._weights[version]

    def state_dict(self) -> dict:
        versions = sorted(self._weights)
        return {"generator": self._generator.get_state(), "versions": versions,
                "weights": [self._weights[v].to_dict() for v in versions]}

    def load_state_dict(self, state: dict) -> None:
        self._generator.set_state(state["generator"])
        self._weights = {int(v): TensorDict(w, batch_size=[]) for v, w in zip(state["versions"], state["weights"])}


def quantise_tensor(x: torch.Tensor, bits: int) -> torch.Tensor:
    """``x`` rounded to the nearest of ``2**bits`` evenly spaced levels from its minimum to its maximum.

    Examples:
        >>> import torch
        >>> quantise_tensor(torch.tensor([0.0, 0.3, 0.7, 1.0]), bits=1).tolist()
        [0.0, 0.0, 1.0, 1.0]
    """
    low, high = x.min(), x.max()
    step = (high - low) / (2**bits - 1)
    if step == 0:
        return x.clone()
    return low + torch.round((x - low) / step) * step


def quantise(weights: TensorDictBase, bits: int | None) -> TensorDictBase:
    """``weights`` with each floating-point tensor quantised to ``bits`` bits (:func:`quantise_tensor`,
    per tensor); other entries (flags, seeds) as they are. ``bits=None``: the weights themselves."""
    if bits is None:
        return weights
    return weights.apply(lambda x: quantise_tensor(x, bits) if x.is_floating_point() else x.clone())


def log_prob_of(policy, tensordict: TensorDictBase, action: torch.Tensor) -> torch.Tensor:
    """The log-probability ``policy`` gives ``action`` in ``tensordict``'s states (no gradient): its own
    ``log_prob_of`` where it has one (a sequence policy), else its distribution's ``log_prob``."""
    with torch.no_grad():
        own = getattr(policy, "log_prob_of", None)
        if own is not None:
            return own(tensordict, action)
        return policy.get_dist(tensordict).log_prob(action)


class BuggyActor(TensorDictModuleBase):
    """A policy whose actor can be broken: while its ``broken`` buffer is set, every action is
    ``landmine`` (broadcast to the action's shape), recorded with the log-probability the wrapped
    policy gives it (what the broken actor reports, as egg's injected answers are scored).

    ``broken`` is part of the module's weights, so the learner breaks an actor for a batch by
    pushing weights with it set; ``landmine`` is a buffer too (pushed, unchanged). Each
    transition records whether its actor was broken (``broken``, beside the action).

    The loop pushes a ``sampling_seed`` with the weights too: at its first action after a push the
    actor's sampling stream (torch's, which the actor's wrapper swaps in) restarts from it, so an
    actor's batch depends on the pushes alone, and actors made afresh on resume sample what the
    uninterrupted run's did (-1: no restart).
    """

    def __init__(self, policy, landmine: torch.Tensor, action_key="action", log_prob_key="action_log_prob"):
        super().__init__()
        self.policy = policy
        self.in_keys, self.out_keys = list(policy.in_keys), [*policy.out_keys, "broken"]
        self.action_key, self.log_prob_key = action_key, log_prob_key
        self.register_buffer("broken", torch.tensor(False))
        self.register_buffer("landmine", torch.as_tensor(landmine).clone())
        self.register_buffer("sampling_seed", torch.tensor(-1, dtype=torch.int64))
        self._sampling_from = -1

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        seed = int(self.sampling_seed)
        if seed != self._sampling_from:
            if seed >= 0:
                torch.manual_seed(seed)
            self._sampling_from = seed
        tensordict = self.policy(tensordict)
        broken = self.broken.expand(tensordict.batch_size).clone()
        if "landmined" in tensordict.keys():  # single answers an InjectedAnswers inside replaced by the landmine
            broken = broken | tensordict.pop("landmined")
        tensordict.set("broken", broken)
        if bool(self.broken):
            action = tensordict.get(self.action_key)
            landmine = self.landmine.to(action.dtype).expand_as(action).clone()
            tensordict.set(self.action_key, landmine)
            tensordict.set(self.log_prob_key, log_prob_of(self.policy, tensordict, landmine).reshape(
                tensordict.get(self.log_prob_key).shape))
            if "discovered" in tensordict.keys():  # the landmine replaced whatever was discovered
                tensordict.set("discovered", torch.zeros_like(tensordict.get("discovered")))
        return tensordict

    def log_prob_of(self, tensordict: TensorDictBase, action: torch.Tensor) -> torch.Tensor:
        return log_prob_of(self.policy, tensordict, action)

    def get_dist(self, tensordict: TensorDictBase):
        return self.policy.get_dist(tensordict)


def reversed_prompt(tensordict: TensorDictBase) -> torch.Tensor:
    """The reversal task's correct answer: the prompt, reversed."""
    return tensordict.get("prompt").flip(-1)


class InjectedAnswers(TensorDictModuleBase):
    """A one-step policy whose answers are, independently per row, replaced by an injected one: with
    probability ``discovery`` by the correct answer (``correct(tensordict)``: a rare success), else with
    probability ``landmines`` by ``landmine`` (a bug that hits single answers, egg's ``bug_prob``); each
    injected answer is recorded with the log-probability the policy gives it or, with ``injected_prob``
    set, with ``log(injected_prob)`` a token (a fixed probability: egg's ``override_token_prob``, 1.0
    in its sweeps, which lets an importance ratio see the injection), and flagged beside the action
    (``discovered``; ``landmined``, which :class:`BuggyActor` folds into ``broken``).

    The draws come from the ``draw_seed`` buffer pushed with the weights (the loop pushes a new one
    with every push), so they are the learner's to checkpoint and the same on every backend.
    """

    def __init__(self, policy, discovery: float = 0.0, landmines: float = 0.0, landmine: torch.Tensor | None = None,
                 correct=reversed_prompt, injected_prob: float | None = None, action_key="action",
                 log_prob_key="action_log_prob"):
        super().__init__()
        if landmines > 0 and landmine is None:
            raise ValueError(f"landmines={landmines!r} needs a landmine answer")
        if injected_prob is not None and not 0 < injected_prob <= 1:
            raise ValueError(f"injected_prob={injected_prob!r} must be None or in (0, 1]")
        self.injected_log_prob = None if injected_prob is None else math.log(injected_prob)
        self.policy, self.discovery, self.landmines, self.correct = policy, float(discovery), float(landmines), correct
        self.landmine = None if landmine is None else torch.as_tensor(landmine).clone()
        self.in_keys, self.out_keys = list(policy.in_keys), list(policy.out_keys)
        self.action_key, self.log_prob_key = action_key, log_prob_key
        self.register_buffer("draw_seed", torch.tensor(0, dtype=torch.int64))
        self._generator, self._seeded_with = None, None

    def __getstate__(self):  # a generator does not pickle: the next forward makes it again from draw_seed
        return {**self.__dict__, "_generator": None, "_seeded_with": None}

    def _draws(self) -> torch.Generator:
        seed = int(self.draw_seed)
        if self._generator is None or self._seeded_with != seed:
            self._generator, self._seeded_with = torch.Generator().manual_seed(seed), seed
        return self._generator

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        tensordict = self.policy(tensordict)
        action, log_prob = tensordict.get(self.action_key), tensordict.get(self.log_prob_key)
        rows = tensordict.batch_size
        draws = self._draws()
        # The discovery draw first, then the landmine's: a run without landmines draws what it always drew.
        discovered = torch.rand(rows, generator=draws) < self.discovery if self.discovery > 0 else torch.zeros(rows, dtype=torch.bool)
        landmined = torch.zeros(rows, dtype=torch.bool)
        if self.landmines > 0:
            landmined = (torch.rand(rows, generator=draws) < self.landmines) & ~discovered
        if self.discovery > 0:
            tensordict.set("discovered", discovered)
        if self.landmines > 0:
            tensordict.set("landmined", landmined)
        hit = discovered | landmined
        if hit.any():
            def by_row(mask, ndim):
                return mask.reshape(*rows, *(1,) * (ndim - len(rows)))

            answer = action
            if self.discovery > 0:
                answer = torch.where(by_row(discovered, action.ndim), self.correct(tensordict), answer)
            if self.landmines > 0:
                answer = torch.where(by_row(landmined, action.ndim), self.landmine.to(action.dtype).expand_as(action), answer)
            if self.injected_log_prob is None:
                scored = log_prob_of(self.policy, tensordict, answer).reshape(log_prob.shape)
            else:
                scored = torch.full_like(log_prob, self.injected_log_prob)
            tensordict.set(self.action_key, answer)
            tensordict.set(self.log_prob_key, torch.where(by_row(hit, log_prob.ndim), scored, log_prob))
        return tensordict

    def log_prob_of(self, tensordict: TensorDictBase, action: torch.Tensor) -> torch.Tensor:
        return log_prob_of(self.policy, tensordict, action)

    def get_dist(self, tensordict: TensorDictBase):
        return self.policy.get_dist(tensordict)


class RewardNoise:
    """Rewards corrupted on arrival: with probability ``rate``, independently per transition, a
    reward is replaced by a fair coin in {0, 1} (on every task: on a control task too, whatever
    its reward scale). The reward as the environment gave it is kept beside it, as ``clean_reward``,
    and which were replaced, as ``noised``.

    Examples:
        >>> import torch
        >>> from tensordict import TensorDict
        >>> batch = TensorDict({"next": {"reward": torch.full((4, 1), 0.5)}}, batch_size=[4])
        >>> RewardNoise(rate=0.0)(batch)["next", "reward"].flatten().tolist()
        [0.5, 0.5, 0.5, 0.5]
    """

    def __init__(self, rate: float, seed: int = 0, reward_key=("next", "reward")):
        self.rate, self.reward_key = float(rate), reward_key
        self._generator = torch.Generator().manual_seed(int(seed) + NOISE_SEED_OFFSET)

    def __call__(self, batch: TensorDictBase) -> TensorDictBase:
        reward = batch.get(self.reward_key)
        batch.set(("next", "clean_reward"), reward.clone())
        if self.rate == 0:
            batch.set(("next", "noised"), torch.zeros(reward.shape, dtype=torch.bool))
            return batch
        hit = torch.rand(reward.shape, generator=self._generator) < self.rate
        batch.set(("next", "noised"), hit)
        coin = torch.randint(0, 2, reward.shape, generator=self._generator).to(reward.dtype)
        batch.set(self.reward_key, torch.where(hit, coin, reward))
        return batch

    def state_dict(self) -> dict:
        return {"generator": self._generator.get_state()}

    def load_state_dict(self, state: dict) -> None:
        self._generator.set_state(state["generator"])


class Breakage:
    """Which actors' next batches come from a broken actor: each actor, each batch, with probability ``rate``."""

    def __init__(self, rate: float, seed: int = 0):
        self.rate = float(rate)
        self._generator = torch.Generator().manual_seed(int(seed) + BUGGY_SEED_OFFSET)

    def draw(self) -> bool:
        if self.rate == 0:
            return False
        return bool(torch.rand((), generator=self._generator) < self.rate)

    def state_dict(self) -> dict:
        return {"generator": self._generator.get_state()}

    def load_state_dict(self, state: dict) -> None:
        self._generator.set_state(state["generator"])


__all__ = [
    "BuggyActor", "Breakage", "InjectedAnswers", "LAG_MODES", "MAX_BITS", "RewardNoise", "WeightHistory", "log_prob_of",
    "quantise", "quantise_tensor", "reversed_prompt",
]
