"""Whole-episode collection for the policy-gradient loop, as TorchRL-layout batches.

:class:`FastEpisodeCollector` steps plain Gymnasium environments, calls the policy
network once per step (batched over environments) with no distribution objects,
and builds one TensorDict per batch of episodes instead of one per step.
:class:`TorchRLEpisodeCollector` uses TorchRL's ``Collector`` and gives batches with
the same keys and meaning.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import torch
from tensordict import TensorDictBase
from torchrl.collectors import Collector
from torchrl.envs.utils import ExplorationType

from torchrl_delight.study.collectors.actions import CategoricalActions, TanhNormalActions
from torchrl_delight.study.collectors.common import EpisodeStats, episode_stats, seeded_torchrl_env
from torchrl_delight.study.envs import shaped_reward
from torchrl_delight.study.envs.slots import COMPILED_SLOTS, make_slots, slot_index
from torchrl_delight.study.modules import ROW_BLOCK
from torchrl_delight.study.replay import nested_tensordict

# Seeds of the environments of one run: env i starts from seed + ENV_SEED_STRIDE * i.
ENV_SEED_STRIDE = 10_000


class MemberDraws:
    """Uniform draws in ``[0, 1)`` (``kind="uniform"``) or standard normal ones
    (``kind="normal"``) for each member from its own NumPy stream, taken in blocks.

    ``Generator.random(n)`` gives the same numbers as ``n`` calls of ``random()`` (and
    ``standard_normal`` likewise), so drawing a block at a time (one NumPy call, not
    one per draw) gives every member the draws it would get one at a time, whatever
    its neighbours consume.
    """

    def __init__(self, seeds: list[int], block: int = 1024, kind: str = "uniform"):
        if kind not in ("uniform", "normal"):
            raise ValueError(f"kind must be 'uniform' or 'normal', got {kind!r}")
        self._rngs = [np.random.default_rng(seed) for seed in seeds]
        self._kind = kind
        self._block = block
        self._draws = np.zeros((len(seeds), block), dtype=np.float32)
        self._next = np.full(len(seeds), block, dtype=np.int64)  # all used: the first take refills
        self._room = 0  # draws every member has left, at least

    def take(self, members: np.ndarray, most: int) -> np.ndarray:
        """One draw for each entry of ``members`` (sorted), member k's in order; at most ``most`` per member."""
        if self._room < most:
            self.refill()
        if most == 1:
            draws = self._draws[members, self._next[members]]
            self._next[members] += 1
        else:
            # Each entry's rank among its member's entries: how far along its stream it draws.
            rank = np.arange(len(members)) - np.searchsorted(members, members)
            draws = self._draws[members, self._next[members] + rank]
            self._next += np.bincount(members, minlength=len(self._rngs))
        self._room -= most
        return draws

    @property
    def table(self) -> np.ndarray:
        """The ``[K, block]`` draws at hand: member k's next is ``table[k, cursor[k]]``."""
        return self._draws

    @property
    def cursor(self) -> np.ndarray:
        """Each member's next draw in :attr:`table`; a consumer that reads the table itself advances it."""
        return self._next

    def refill(self) -> None:
        """Every member's unused draws moved to the front of its row, the rest of the row drawn afresh."""
        for k in range(len(self._rngs)):
            self._load(k, self._draws[k, self._next[k] :].copy())
        self._room = self._block

    def invalidate(self) -> None:
        """After a consumer advanced :attr:`cursor` itself: the next :meth:`take` refills first."""
        self._room = 0

    def _load(self, k: int, pending: np.ndarray) -> None:
        rng, n = self._rngs[k], self._block - len(pending)
        fresh = (rng.random(n) if self._kind == "uniform" else rng.standard_normal(n)).astype(np.float32)
        self._draws[k] = np.concatenate([pending, fresh])
        self._next[k] = 0

    def member_state(self, k: int) -> dict:
        return {"rng": self._rngs[k].bit_generator.state, "pending": self._draws[k, self._next[k] :].tolist()}

    def load_member_state(self, k: int, state: dict) -> None:
        self._rngs[k].bit_generator.state = state["rng"]
        self._load(k, np.array(state.get("pending", []), dtype=np.float32))
        self._room = 0  # the others' blocks are as they were; the next take refills them all


class FastEpisodeCollector:
    """Runs each member's ``n_envs`` Gymnasium environments to the end of one episode each.

    A population's members (one per seed) are stepped side by side: one policy call
    per step for all of them (``policy`` maps a ``[K, n_envs, obs]`` NumPy array to what
    ``actions`` reads: ``[K, n_envs, actions]`` logits, a NumPy array, for the default
    :class:`~torchrl_delight.study.collectors.actions.CategoricalActions`, as
    :class:`~torchrl_delight.study.modules.StackedMLP` and its ``acting_forward()``
    give; ``(loc, scale)`` tensors for
    :class:`~torchrl_delight.study.collectors.actions.TanhNormalActions`; it is called
    under ``torch.no_grad``), one environment step per live episode
    (:func:`~torchrl_delight.study.envs.slots.make_slots`).
    Each member draws its actions from its own random stream (seeded by its seed) and
    its environments from their own seeds, so a member's episodes do not depend on its
    neighbours.

    :meth:`collect` returns a ``[K, T]`` batch in TorchRL's layout, each member's
    episodes concatenated along time (``traj_format="cat"``) and padded to the
    longest member's (:func:`padded_horizon`): ``observation``, ``action``, ``done``/``terminated``/``truncated``
    and ``("next", ...)`` with ``observation``, ``reward`` (shaped), ``true_reward``,
    ``done``, ``terminated``, ``truncated``, plus ``("collector", "traj_ids")`` and
    ``("collector", "mask")`` (false on padding, which TorchRL's losses skip).
    Actions are sampled (``actions``' most likely one if ``deterministic``): integer
    indices for a discrete task, ``[K, T, action_size]`` floats for a continuous one.

    With ``compiled`` (the default), a batch on compiled slots (CartPole-v1, Acrobot-v1)
    under a sampled softmax policy that exposes its weights (``StackedMLP.acting_forward()``)
    and the task's own rewards is collected as one compiled call
    (:mod:`~torchrl_delight.study.collectors.compiled`): the same batch as the step-by-step
    loop, which every other batch takes (and every batch with ``compiled=False``).
    """

    def __init__(
        self,
        env_id: str,
        policy: Callable[[np.ndarray], object],
        seeds: list[int],
        n_envs: int = 1,
        reward_shaping: str = "none",
        deterministic: bool = False,
        actions: CategoricalActions | TanhNormalActions | None = None,
        compiled: bool = True,
    ):
        self.deterministic = deterministic
        self.sampler = CategoricalActions() if actions is None else actions
        self.n_envs = n_envs
        n_slots = len(seeds) * n_envs
        self.envs = make_slots(env_id, n_slots)  # member k's environment i is slot k * n_envs + i
        self._compiled = compiled_episodes(self.envs, policy, self.sampler, deterministic, reward_shaping) if compiled else None
        self.policy = policy
        self.reward_shaping = reward_shaping
        self._reset_seeds = [[seed + ENV_SEED_STRIDE * i for i in range(n_envs)] for seed in seeds]
        self._draws = MemberDraws(seeds, kind=self.sampler.draw_kind)
        self._episodes_started = [0] * len(seeds)
        max_steps = self.envs.max_episode_steps or 100_000
        # Time-major: step t of every slot's episode is row t (all a batch's episodes start together).
        self._obs = np.zeros((max_steps + 1, n_slots, self.envs.observation_size), dtype=np.float32)
        self._action = self.sampler.storage(max_steps, n_slots)
        self._true_reward = np.zeros((max_steps, n_slots), dtype=np.float32)
        # Without shaping the reward learned from is the true one: one array serves both.
        self._reward = self._true_reward if reward_shaping == "none" else np.zeros_like(self._true_reward)
        # An episode's steps before its last are neither terminal nor truncated: only its last step's flags are kept.
        self._terminated = np.zeros(n_slots, dtype=np.bool_)
        self._truncated = np.zeros(n_slots, dtype=np.bool_)

    @property
    def members(self) -> int:
        return len(self._reset_seeds)

    @property
    def compiled(self) -> bool:
        """Whether batches are collected as one compiled call (else step by step)."""
        return self._compiled is not None

    def collect(self, counts: list[int]) -> tuple[TensorDictBase, list[list[EpisodeStats]]]:
        """``counts[k]`` episodes of member ``k`` (0: it sits this batch out), and each member's episode stats."""
        counts = [_episode_count(n, self.n_envs, allow_zero=True) for n in counts]
        if len(counts) != self.members:
            raise ValueError(f"counts must give one number per member ({self.members}), got {len(counts)}")
        live = self._start_episodes(counts)  # the live episodes' slots, member by member
        lengths = np.zeros(self._obs.shape[1], dtype=np.int64)
        if self._compiled is not None:
            run_episodes, weights = self._compiled
            run_episodes(self.envs, weights, self._draws, live, self.n_envs, self._obs, self._action,
                         self._true_reward, self._terminated, self._truncated, lengths)
        else:
            self._step_episodes(live, lengths)
        lengths = lengths.reshape(self.members, self.n_envs)
        batch = self._as_tensordict(counts, lengths)
        stats = [
            [EpisodeStats(float(self._true_reward[:n, k * self.n_envs + i].sum()), float(self._reward[:n, k * self.n_envs + i].sum()), int(n))
             for i, n in enumerate(lengths[k, : counts[k]])]
            for k in range(self.members)
        ]
        for k, n in enumerate(counts):
            self._episodes_started[k] += n
        return batch, stats

    def _step_episodes(self, live: np.ndarray, lengths: np.ndarray) -> None:
        """Step the ``live`` slots' episodes to their ends, one policy call and one environment call a step."""
        shaping, n_slots, t = self.reward_shaping, len(lengths), 0
        with torch.no_grad():
            while len(live):
                actions = self._actions(self._obs[t], live)
                obs, reward, terminated, truncated = self.envs.step(live, actions)
                rows = slot_index(live, n_slots)
                self._obs[t + 1, rows] = obs
                self._action[t, rows] = actions
                self._true_reward[t, rows] = reward
                if shaping != "none":
                    self._reward[t, rows] = shaped_reward(shaping, reward, obs, terminated)
                self._terminated[rows] = terminated
                self._truncated[rows] = truncated
                lengths[rows] = t = t + 1
                ended = terminated | truncated
                if ended.any():
                    live = live[~ended]

    def _start_episodes(self, counts: list[int]) -> np.ndarray:
        n_envs = self.n_envs
        for k, n in enumerate(counts):
            first = self._episodes_started[k] == 0 and n > 0
            for i in range(n):
                self._obs[0, k * n_envs + i] = self.envs.reset(k * n_envs + i, seed=self._reset_seeds[k][i] if first else None)
            if first:  # the environments this batch leaves idle are seeded too, for the batches after it
                for i in range(n, n_envs):
                    self.envs.reset(k * n_envs + i, seed=self._reset_seeds[k][i])
        return np.array([k * n_envs + i for k, n in enumerate(counts) for i in range(n)], dtype=np.int64)

    def _actions(self, observation: np.ndarray, live: np.ndarray) -> np.ndarray:
        """The live slots' actions from one policy call (every slot's ``observation``); member k's draws come from its stream."""
        output = self.policy(observation.reshape(self.members, self.n_envs, -1))
        if self.deterministic:
            return self.sampler(output, live, None)
        members = live // self.n_envs if self.n_envs > 1 else live
        per_action = self.sampler.draws_per_action
        if per_action > 1:  # an action's draws are consecutive in its member's stream
            members = np.repeat(members, per_action)
        return self.sampler(output, live, self._draws.take(members, self.n_envs * per_action))

    def _as_tensordict(self, counts: list[int], lengths: np.ndarray) -> TensorDictBase:
        horizon = padded_horizon(max(int(lengths[k, :n].sum()) for k, n in enumerate(counts)))
        K = self.members
        obs_size = self._obs.shape[-1]
        observation = np.zeros((K, horizon, obs_size), dtype=np.float32)
        next_observation = np.zeros_like(observation)
        action = np.zeros((K, horizon, *self._action.shape[2:]), dtype=self._action.dtype)
        reward = np.zeros((K, horizon, 1), dtype=np.float32)
        true_reward = np.zeros_like(reward)
        terminated = np.ones((K, horizon, 1), dtype=np.bool_)  # padding: a terminal step, masked out
        truncated = np.zeros((K, horizon, 1), dtype=np.bool_)
        mask = np.zeros((K, horizon), dtype=np.bool_)
        traj_ids = np.full((K, horizon), -1, dtype=np.int64)
        for k, n in enumerate(counts):
            start = 0
            for i in range(n):
                slot, length = k * self.n_envs + i, int(lengths[k, i])
                span = slice(start, start + length)
                observation[k, span] = self._obs[:length, slot]
                next_observation[k, span] = self._obs[1 : length + 1, slot]
                action[k, span] = self._action[:length, slot]
                reward[k, span, 0] = self._reward[:length, slot]
                true_reward[k, span, 0] = self._true_reward[:length, slot]
                terminated[k, span, 0] = False
                terminated[k, start + length - 1, 0] = self._terminated[slot]
                truncated[k, start + length - 1, 0] = self._truncated[slot]
                mask[k, span] = True
                traj_ids[k, span] = self._episodes_started[k] + i
                start += length
        terminated_t, truncated_t = torch.from_numpy(terminated), torch.from_numpy(truncated)
        not_done = torch.zeros(K, horizon, 1, dtype=torch.bool)
        return nested_tensordict(
            {
                ("observation",): torch.from_numpy(observation),
                ("action",): torch.from_numpy(action),
                ("done",): not_done,
                ("terminated",): not_done.clone(),
                ("truncated",): not_done.clone(),
                ("next", "observation"): torch.from_numpy(next_observation),
                ("next", "reward"): torch.from_numpy(reward),
                ("next", "true_reward"): torch.from_numpy(true_reward),
                ("next", "done"): terminated_t | truncated_t,
                ("next", "terminated"): terminated_t,
                ("next", "truncated"): truncated_t,
                ("collector", "traj_ids"): torch.from_numpy(traj_ids),
                ("collector", "mask"): torch.from_numpy(mask),
            },
            (K, horizon),
        )

    def member_state(self, k: int) -> dict:
        slots = range(k * self.n_envs, (k + 1) * self.n_envs)
        return {
            "episodes_started": self._episodes_started[k],
            "env_rng": [self.envs.rng_state(slot) for slot in slots],
            "action_draws": self._draws.member_state(k),
        }

    def load_member_state(self, k: int, state: dict) -> None:
        self._episodes_started[k] = state["episodes_started"]
        for slot, rng in zip(range(k * self.n_envs, (k + 1) * self.n_envs), state["env_rng"]):
            self.envs.set_rng_state(slot, rng)
        self._draws.load_member_state(k, state["action_draws"])

    def close(self) -> None:
        self.envs.close()


def compiled_episodes(envs, policy, sampler, deterministic: bool, reward_shaping: str):
    """``(run_episodes, weights)`` where a batch can be collected as one compiled call
    (:mod:`~torchrl_delight.study.collectors.compiled`, imported only for compiled slots); None otherwise."""
    if not isinstance(envs, COMPILED_SLOTS):
        return None
    from torchrl_delight.study.collectors.compiled import compiled_policy, run_episodes

    weights = compiled_policy(envs, policy, sampler, deterministic, reward_shaping)
    return None if weights is None else (run_episodes, weights)


def _episode_count(n_episodes: int | None, most: int, allow_zero: bool = False) -> int:
    if n_episodes is None:
        return most
    least = 0 if allow_zero else 1
    if not least <= n_episodes <= most:
        raise ValueError(f"n_episodes must be between {least} and {most} (the collector's n_envs), got {n_episodes}")
    return n_episodes


class TorchRLEpisodeCollector:
    """TorchRL's ``Collector`` (``trajs_per_batch``, ``traj_format="cat"``) over ``GymEnv``, for one member.

    Same keys and meaning as :class:`FastEpisodeCollector`'s batches (a population
    of one: ``[1, T]``), plus the policy's own outputs (``logits``,
    ``action_log_prob``). ``n_envs`` episodes are collected one after another from one
    environment; actions are drawn from torch's global random stream.
    """

    def __init__(
        self,
        env_id: str,
        actor,
        n_envs: int = 1,
        reward_shaping: str = "none",
        seed: int = 0,
        deterministic: bool = False,
    ):
        self._collector = Collector(
            seeded_torchrl_env(env_id, reward_shaping, seed),
            actor,
            exploration_type=ExplorationType.DETERMINISTIC if deterministic else ExplorationType.RANDOM,
            frames_per_batch=1,
            trajs_per_batch=n_envs,
            traj_format="cat",
            total_frames=-1,
            auto_register_policy_transforms=False,
        )
        self._batches = iter(self._collector)
        self.n_envs = n_envs

    members = 1

    def collect(self, counts: list[int]) -> tuple[TensorDictBase, list[list[EpisodeStats]]]:
        """The next ``n_envs`` episodes, or the first ``counts[0]`` of them (the rest are dropped)."""
        (n,) = counts
        n = _episode_count(n, self.n_envs)
        batch = next(self._batches)
        if n < self.n_envs:
            _, lengths = torch.unique_consecutive(batch.get(("collector", "traj_ids")), return_counts=True)
            batch = batch[: int(lengths[:n].sum())]
        batch.set(("collector", "mask"), torch.ones(batch.shape, dtype=torch.bool))
        return batch.unsqueeze(0), [episode_stats(batch)]

    def member_state(self, k: int) -> dict:
        return {}

    def load_member_state(self, k: int, state: dict) -> None:
        """TorchRL's collector keeps its own environment state; a resumed run restarts it."""

    def close(self) -> None:
        self._collector.shutdown()


def padded_horizon(longest: int) -> int:
    """A batch's time steps: its longest member's, rounded up to whole blocks of
    :data:`~torchrl_delight.study.modules.ROW_BLOCK` (at least one), so that a member's
    numbers do not depend on how much longer its neighbours' episodes are (the networks
    sum gradients in such blocks; elementwise kernels step in SIMD blocks that divide it
    and would round a member's last few steps one by one)."""
    return max(-(-longest // ROW_BLOCK), 1) * ROW_BLOCK
