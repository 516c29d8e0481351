"""Fixed-length rollouts for PPO: every member steps its own environment the same number
of steps, episodes continuing across rollouts, as TorchRL batches.

Unlike whole-episode collection (:mod:`~torchrl_delight.study.collectors.episodes`),
no member waits for another's episode to end: a rollout is ``steps`` steps of every
member in lockstep, an environment that finishes an episode is reset on the next step.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import torch
from tensordict import TensorDictBase

from torchrl_delight.study.collectors.actions import CategoricalActions, TanhNormalActions
from torchrl_delight.study.collectors.common import EpisodeStats
from torchrl_delight.study.collectors.episodes import MemberDraws
from torchrl_delight.study.envs import shaped_reward
from torchrl_delight.study.envs.slots import make_slots
from torchrl_delight.study.replay import nested_tensordict


class RolloutCollector:
    """``steps``-step rollouts of one environment per member (member k's seeded by ``seeds[k]``).

    :meth:`collect` returns a ``[K, steps]`` batch in TorchRL's layout
    (``observation``, ``action``, ``("next", ...)`` with ``observation``, ``reward``,
    ``done``, ``terminated``, ``truncated``) and each member's episodes that ended in
    it. ``policy`` and ``actions`` are as for
    :class:`~torchrl_delight.study.collectors.episodes.FastEpisodeCollector`; each
    member draws from its own stream.

    ``reward_shaping`` (MountainCar's, :func:`~torchrl_delight.study.envs.shaped_reward`)
    gives the reward learned from; episode stats carry the true and the shaped return.

    A checkpoint (:meth:`member_state`) keeps a member's environment and draw streams,
    its step count and its episode in progress, so that a resumed member continues that
    episode exactly: an env that can keep its episode itself (a DM Control task:
    ``episode_state``) keeps it; for any other, the collector keeps the episode's start
    (the env's random stream before its reset, or the seed of a member's first one) and
    its actions so far, and replays them on resume (the env's steps are deterministic
    given its stream, so replaying them ends where the checkpoint was).
    """

    def __init__(
        self,
        env_id: str,
        policy: Callable[[np.ndarray], object],
        seeds: list[int],
        steps: int,
        actions: CategoricalActions | TanhNormalActions | None = None,
        reward_shaping: str = "none",
    ):
        self.envs = make_slots(env_id, len(seeds))
        self.policy, self.steps = policy, steps
        self.sampler = CategoricalActions() if actions is None else actions
        self._draws = MemberDraws(seeds, kind=self.sampler.draw_kind)
        self._seeds = list(seeds)
        K = len(seeds)
        self._obs = np.zeros((steps, K, self.envs.observation_size), dtype=np.float32)
        self._next_obs = np.zeros_like(self._obs)  # differs from the next step's where an episode ended
        self._action = self.sampler.storage(steps, K)
        self._reward = np.zeros((steps, K), dtype=np.float32)
        self.reward_shaping = reward_shaping
        self._episode_shaped_return = np.zeros(K, dtype=np.float64)
        # The episode in progress, for a checkpoint: its start (("seed", s) or ("rng", state)) and actions so far.
        self._episode_start: list = [None] * K
        self._episode_actions: list[list] = [[] for _ in range(K)]
        self._terminated = np.zeros((steps, K), dtype=np.bool_)
        self._truncated = np.zeros((steps, K), dtype=np.bool_)
        self._current = np.zeros((K, self.envs.observation_size), dtype=np.float32)
        self._needs_reset = np.ones(K, dtype=np.bool_)
        self._first_reset = np.ones(K, dtype=np.bool_)
        self._episode_return = np.zeros(K, dtype=np.float64)
        self._episode_length = np.zeros(K, dtype=np.int64)
        self.steps_taken = [0] * K  # per member, over all rollouts (a PPO run's budget counts these)

    @property
    def members(self) -> int:
        return len(self._seeds)

    def collect(self) -> tuple[TensorDictBase, list[list[EpisodeStats]]]:
        K, everyone = self.members, np.arange(self.members)
        finished: list[list[EpisodeStats]] = [[] for _ in range(K)]
        per_action = self.sampler.draws_per_action
        shaping = self.reward_shaping
        segment = np.zeros(K, dtype=np.int64)  # where each member's episode in progress began in this rollout
        draw_members = np.repeat(everyone, per_action) if per_action > 1 else everyone
        with torch.no_grad():
            for t in range(self.steps):
                for k in np.flatnonzero(self._needs_reset):
                    self._current[k] = self._reset(int(k))
                    segment[k] = t
                self._obs[t] = self._current
                output = self.policy(self._current.reshape(K, 1, -1))
                actions = self.sampler(output, everyone, self._draws.take(draw_members, per_action))
                obs, reward, terminated, truncated = self.envs.step(everyone, actions)
                learned = reward if shaping == "none" else shaped_reward(shaping, reward, obs, terminated)
                self._action[t], self._reward[t] = actions, learned
                self._terminated[t], self._truncated[t] = terminated, truncated
                self._next_obs[t] = obs
                self._current = obs
                self._episode_return += reward
                self._episode_shaped_return += learned
                self._episode_length += 1
                for k in np.flatnonzero(terminated | truncated):
                    finished[k].append(EpisodeStats(float(self._episode_return[k]), float(self._episode_shaped_return[k]), int(self._episode_length[k])))
                    self._episode_return[k], self._episode_shaped_return[k], self._episode_length[k] = 0.0, 0.0, 0
                    self._needs_reset[k] = True
        for k in range(K):
            self.steps_taken[k] += self.steps
            if not self._needs_reset[k]:  # the episode goes on into the next rollout: keep its actions
                self._episode_actions[k].append(self._action[segment[k]:, k].copy())
        return self._as_tensordict(), finished

    def _as_tensordict(self) -> TensorDictBase:
        def member_major(array):
            return torch.from_numpy(np.ascontiguousarray(np.swapaxes(array, 0, 1)))

        terminated = member_major(self._terminated[..., None])
        truncated = member_major(self._truncated[..., None])
        not_done = torch.zeros_like(terminated)
        return nested_tensordict(
            {
                ("observation",): member_major(self._obs),
                ("action",): member_major(self._action),
                ("done",): not_done,
                ("terminated",): not_done.clone(),
                ("truncated",): not_done.clone(),
                ("next", "observation"): member_major(self._next_obs),
                ("next", "reward"): member_major(self._reward[..., None]),
                ("next", "done"): terminated | truncated,
                ("next", "terminated"): terminated,
                ("next", "truncated"): truncated,
            },
            (self.members, self.steps),
        )

    def _reset(self, k: int) -> np.ndarray:
        """Start member k's next episode (its first from its seed), noting where it started."""
        if self._first_reset[k]:
            self._episode_start[k] = ("seed", self._seeds[k])
            observation = self.envs.reset(k, seed=self._seeds[k])
        else:
            self._episode_start[k] = ("rng", self.envs.rng_state(k))
            observation = self.envs.reset(k, seed=None)
        self._first_reset[k] = self._needs_reset[k] = False
        self._episode_actions[k] = []
        return observation

    def _episode_action_rows(self, k: int) -> np.ndarray:
        """Member k's actions in its episode in progress, one row each."""
        chunks = self._episode_actions[k]
        return np.concatenate(chunks) if chunks else self._action[:0, k]

    def member_state(self, k: int) -> dict:
        state = {"env_rng": self.envs.rng_state(k), "action_draws": self._draws.member_state(k),
                 "steps_taken": self.steps_taken[k], "started": not self._first_reset[k]}
        if not self._needs_reset[k]:  # an episode in progress: continued on resume
            own = getattr(self.envs, "episode_state", lambda k: None)(k)
            kind, start = self._episode_start[k]
            state["episode"] = {
                "env": own,  # the env's own (a DM Control task), else None: replayed from here
                "start_kind": kind, "start": start,
                "actions": self._episode_action_rows(k).tolist(),
                "return": float(self._episode_return[k]), "shaped_return": float(self._episode_shaped_return[k]),
                "length": int(self._episode_length[k]),
            }
        return state

    def load_member_state(self, k: int, state: dict) -> None:
        self.envs.set_rng_state(k, state["env_rng"])
        self._draws.load_member_state(k, state["action_draws"])
        self.steps_taken[k] = state["steps_taken"]
        self._first_reset[k] = not state["started"]
        episode = state.get("episode")
        if episode is None:  # between episodes: the next starts afresh
            self._needs_reset[k] = True
            self._episode_return[k], self._episode_shaped_return[k], self._episode_length[k] = 0.0, 0.0, 0
            return
        self._episode_start[k] = (episode["start_kind"], episode["start"])
        self._episode_actions[k] = [np.asarray(episode["actions"], dtype=self._action.dtype).reshape(
            len(episode["actions"]), *self._action.shape[2:])]
        if episode["env"] is not None:
            self._current[k] = self.envs.set_episode_state(k, episode["env"])
        else:
            self._current[k] = self._replay(k, episode)
        self._episode_return[k], self._episode_length[k] = episode["return"], episode["length"]
        self._episode_shaped_return[k] = episode["shaped_return"]
        self._needs_reset[k] = False

    def _replay(self, k: int, episode: dict) -> np.ndarray:
        """Member k's episode in progress, replayed from its start: its current observation.

        The env's random stream ends as the checkpoint left it (the reset's draws and any
        of its steps' are replayed); checked against the saved stream."""
        saved = self.envs.rng_state(k)
        if episode["start_kind"] == "seed":
            observation = self.envs.reset(k, seed=int(episode["start"]))
        else:
            self.envs.set_rng_state(k, episode["start"])
            observation = self.envs.reset(k, seed=None)
        slot = np.array([k])
        for action in self._episode_action_rows(k):
            obs, _, terminated, truncated = self.envs.step(slot, np.asarray(action)[None])
            if terminated[0] or truncated[0]:
                raise ValueError("the checkpoint's episode in progress ended when replayed")
            observation = obs[0]
        if _plain(self.envs.rng_state(k)) != _plain(saved):
            raise ValueError("the checkpoint's episode in progress did not replay to its saved random stream")
        return observation

    def close(self) -> None:
        self.envs.close()


def _plain(value):
    """``value`` with its arrays as lists, for comparing random-stream states."""
    if isinstance(value, dict):
        return {key: _plain(item) for key, item in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(item) for item in value]
    if isinstance(value, np.ndarray):
        return value.tolist()
    return value
