"""Replay buffers that hand the loss TorchRL-layout batches.

:class:`TransitionBuffer` holds uniform ring buffers (one per member of a population) written one transition at a
time without building a TensorDict per step (TorchRL's ``ReplayBuffer.add`` +
``sample`` cost about 0.25 ms per env step here, more than the whole DQN update
budget). :class:`PrioritizedTransitionBuffer` is TorchRL's prioritized buffer
behind the same interface.
"""

from __future__ import annotations

import numpy as np
import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.data import LazyTensorStorage, TensorDictPrioritizedReplayBuffer


def nested_tensordict(flat: dict[tuple, torch.Tensor], batch_size: int | tuple[int, ...]) -> TensorDict:
    """A TensorDict from ``{("next", "reward"): tensor, ...}`` whose tensors all lead with ``batch_size``.

    Built without TensorDict's per-entry checks, by its private constructor
    ``TensorDict._new_unsafe``: the layout is fixed and consistent, and the checks are a
    measurable share of a sampled DQN update. With TensorDict's public constructor a
    batch costs about 50 us more here, and train.py's update with its sample 1.03-1.05x
    as long for a solo run, 0.98-1.02x per member of eight (three runs of ``python
    benchmarks/dqn_update.py --rows replay``, medians of 9-15 alternated rounds).
    ``tests/test_collectors.py`` checks the batches it builds against TorchRL's own.
    """
    return _build(nested_dict(flat), batch_shape(batch_size))


def batch_shape(batch_size: int | tuple[int, ...]) -> torch.Size:
    return torch.Size([batch_size] if isinstance(batch_size, int) else batch_size)


def nested_dict(flat: dict[tuple, torch.Tensor]) -> dict:
    """``{("next", "reward"): t}`` as ``{"next": {"reward": t}}``."""
    nested: dict = {}
    for key, tensor in flat.items():
        node = nested
        for part in key[:-1]:
            node = node.setdefault(part, {})
        node[key[-1]] = tensor
    return nested


def _build(nested: dict, shape: torch.Size) -> TensorDict:
    return TensorDict._new_unsafe(
        {k: _build(v, shape) if isinstance(v, dict) else v for k, v in nested.items()}, batch_size=shape
    )


def transition_layout(obs_size: int) -> dict[tuple, tuple[tuple, np.dtype]]:
    """TorchRL keys of one transition -> (per-sample shape, dtype)."""
    return {
        ("observation",): ((obs_size,), np.float32),
        ("action",): ((), np.int64),
        ("next", "observation"): ((obs_size,), np.float32),
        ("next", "reward"): ((1,), np.float32),
        ("next", "done"): ((1,), np.bool_),
        ("next", "terminated"): ((1,), np.bool_),
        ("next", "truncated"): ((1,), np.bool_),
    }


class TransitionBuffer:
    """Uniform ring buffers of ``(s, a, r, s', terminated, truncated)``, one per member of a population.

    Every key is one ``[K, capacity, ...]`` array; member ``k`` writes to row ``k``
    (:meth:`add`) and samples its indices from its own random stream (seeded by its
    seed), so its batches do not depend on its neighbours. :meth:`sample` returns a
    ``[K, batch_size]`` batch in TorchRL's layout; a member told not to learn draws
    nothing and gets copies of its row's first slot (the loss's output for it is not
    trained on). A solo run's buffer has one member.
    """

    prioritized = False

    def __init__(self, capacity: int, obs_size: int, seeds: list[int] = (0,)):
        self.capacity, self.members = int(capacity), len(seeds)
        shape = (self.members, self.capacity)
        self._arrays = {
            key: np.zeros((*shape, *sample), dtype=dtype) for key, (sample, dtype) in transition_layout(obs_size).items()
        }
        # Tensor views of the same memory: writes go through numpy, sampling through torch.
        self._flat = {key: torch.from_numpy(a).view(-1, *a.shape[2:]) for key, a in self._arrays.items()}
        self._generators = [torch.Generator().manual_seed(int(seed) + REPLAY_SEED_OFFSET) for seed in seeds]
        self._cursor = np.zeros(self.members, dtype=np.int64)
        self._size = np.zeros(self.members, dtype=np.int64)

    def __len__(self) -> int:
        """Member 0's transitions (a solo run's)."""
        return int(self._size[0])

    def size(self, k: int) -> int:
        return int(self._size[k])

    def add(self, k: int, obs, action, reward, next_obs, terminated, truncated) -> None:
        """One transition of member k."""
        i = int(self._cursor[k])
        arrays = self._arrays
        arrays[("observation",)][k, i] = obs
        arrays[("action",)][k, i] = action
        arrays[("next", "observation")][k, i] = next_obs
        arrays[("next", "reward")][k, i] = reward
        arrays[("next", "done")][k, i] = terminated or truncated
        arrays[("next", "terminated")][k, i] = terminated
        arrays[("next", "truncated")][k, i] = truncated
        self._cursor[k] = (i + 1) % self.capacity
        self._size[k] = min(int(self._size[k]) + 1, self.capacity)

    def add_steps(self, members: np.ndarray, obs, action, reward, next_obs, terminated, truncated) -> None:
        """One transition for each of ``members`` (distinct indices): rows of the other arguments, in that order.

        One write per field for all of them (for a single member, :meth:`add`'s scalar
        writes, which cost a third of the array writes' overhead).
        """
        if len(members) == 1:
            self.add(int(members[0]), obs[0], action[0], reward[0], next_obs[0], bool(terminated[0]), bool(truncated[0]))
            return
        rows = self._cursor[members]
        arrays = self._arrays
        terminated, truncated = np.asarray(terminated), np.asarray(truncated)
        arrays[("observation",)][members, rows] = obs
        arrays[("action",)][members, rows] = action
        arrays[("next", "observation")][members, rows] = next_obs
        arrays[("next", "reward")][members, rows, 0] = reward
        arrays[("next", "done")][members, rows, 0] = terminated | truncated
        arrays[("next", "terminated")][members, rows, 0] = terminated
        arrays[("next", "truncated")][members, rows, 0] = truncated
        self._cursor[members] = (rows + 1) % self.capacity
        self._size[members] = np.minimum(self._size[members] + 1, self.capacity)

    def extend(self, batch: TensorDictBase, k: int = 0) -> None:
        """Add a TorchRL batch of transitions (e.g. from a ``Collector``) to member k's buffer."""
        for t in range(batch.shape[0]):
            row = batch[t]
            self.add(
                k,
                row["observation"].numpy(),
                int(row["action"]),
                row["next", "reward"].numpy(),
                row["next", "observation"].numpy(),
                bool(row["next", "terminated"]),
                bool(row["next", "truncated"]),
            )

    def sample(self, batch_size: int, learning: list[bool] | None = None) -> TensorDictBase:
        rows = []
        for k in range(self.members):
            if learning is None or learning[k]:
                rows.append(torch.randint(int(self._size[k]), (batch_size,), generator=self._generators[k]) + k * self.capacity)
            else:
                rows.append(torch.full((batch_size,), k * self.capacity))
        index = torch.cat(rows) if self.members > 1 else rows[0]
        shape = (self.members, batch_size)
        return nested_tensordict(
            {key: flat.index_select(0, index).view(*shape, *flat.shape[1:]) for key, flat in self._flat.items()}, shape
        )

    def update_priority(self, batch: TensorDictBase) -> None:
        """Uniform sampling: nothing to update."""

    def member_state(self, k: int) -> dict:
        """Member k's stored transitions as tensors (a checkpoint is loaded weights-only), cursor, size, stream."""
        size = int(self._size[k])
        return {
            "arrays": {"/".join(key): torch.from_numpy(a[k, :size].copy()) for key, a in self._arrays.items()},
            "cursor": int(self._cursor[k]), "size": size, "generator": self._generators[k].get_state(),
        }

    def load_member_state(self, k: int, state: dict) -> None:
        for key, array in self._arrays.items():
            stored = state["arrays"]["/".join(key)].numpy()
            array[k, : len(stored)] = stored
        self._cursor[k], self._size[k] = state["cursor"], state["size"]
        self._generators[k].set_state(state["generator"])


# A member's replay stream starts from its seed plus this (its networks use the seed itself).
REPLAY_SEED_OFFSET = 104_729


# The prioritized sampler's trees of priorities (sums and minima over the leaves).
SEGMENT_TREES = ("_sum_tree", "_min_tree")


class PrioritizedTransitionBuffer:
    """TorchRL's ``TensorDictPrioritizedReplayBuffer`` behind :class:`TransitionBuffer`'s interface, for one member.

    The loss writes ``td_error`` into the sampled batch; :meth:`update_priority` passes
    it back to the sampler, and the batch's ``priority_weight`` reaches the loss as
    importance weights. Solo runs only (population mode refuses prioritized replay):
    batches are ``[1, batch_size]``, a population of one, and samples come from
    torch's global random stream, as TorchRL's sampler draws them.
    """

    prioritized = True
    members = 1

    def __init__(self, capacity: int, obs_size: int, alpha: float = 0.6, beta: float = 0.4):
        self.capacity = int(capacity)
        self._buffer = TensorDictPrioritizedReplayBuffer(
            alpha=alpha, beta=beta, storage=LazyTensorStorage(self.capacity), priority_key="td_error"
        )

    def __len__(self) -> int:
        return len(self._buffer)

    def size(self, k: int) -> int:
        return len(self._buffer)

    def add(self, k: int, obs, action, reward, next_obs, terminated, truncated) -> None:
        flag = lambda value: torch.tensor([bool(value)])  # noqa: E731
        self._buffer.add(
            TensorDict(
                {
                    "observation": torch.as_tensor(obs, dtype=torch.float32),
                    "action": torch.as_tensor(action, dtype=torch.int64),
                    "next": {
                        "observation": torch.as_tensor(next_obs, dtype=torch.float32),
                        "reward": torch.as_tensor(reward, dtype=torch.float32).reshape(1),
                        "done": flag(terminated or truncated),
                        "terminated": flag(terminated),
                        "truncated": flag(truncated),
                    },
                },
                batch_size=[],
            )
        )

    def add_steps(self, members: np.ndarray, obs, action, reward, next_obs, terminated, truncated) -> None:
        """:meth:`add` for its one member (``members`` is ``[0]``), rows as :class:`TransitionBuffer` takes them."""
        for j, k in enumerate(np.asarray(members).tolist()):
            self.add(k, obs[j], action[j], reward[j], next_obs[j], terminated[j], truncated[j])

    def extend(self, batch: TensorDictBase) -> None:
        self._buffer.extend(batch.select(*[k for k in transition_layout(1)], strict=False))

    def sample(self, batch_size: int, learning: list[bool] | None = None) -> TensorDictBase:
        return self._buffer.sample(batch_size).unsqueeze(0)

    def update_priority(self, batch: TensorDictBase) -> None:
        self._buffer.update_tensordict_priority(batch.squeeze(0))

    def member_state(self, k: int) -> dict:
        return self.state_dict()

    def load_member_state(self, k: int, state: dict) -> None:
        self.load_state_dict(state)

    def state_dict(self) -> dict:
        """TorchRL's buffer state, with the sampler's segment trees (compiled objects, which a
        weights-only load refuses) stored as tensors of their leaves."""
        state = self._buffer.state_dict()
        sampler = state["_sampler"]
        leaves = np.arange(self.capacity)
        trees = {name: torch.as_tensor(sampler[name][leaves]) for name in SEGMENT_TREES}
        return {**state, "_sampler": {**sampler, **trees}}

    def load_state_dict(self, state: dict) -> None:
        sampler = state["_sampler"]
        leaves = torch.arange(self.capacity)
        trees = {}
        for name in SEGMENT_TREES:
            tree = type(getattr(self._buffer.sampler, name))(self.capacity)
            tree[leaves] = sampler[name]
            trees[name] = tree
        self._buffer.load_state_dict({**state, "_sampler": {**sampler, **trees}})


def make_buffer(
    capacity: int, obs_size: int, seeds: list[int], prioritized: bool = False, alpha: float = 0.6, beta: float = 0.4
):
    """Uniform replay for each seed's member, or TorchRL's prioritized buffer for a solo run."""
    if prioritized:
        if len(seeds) != 1:
            raise ValueError(f"prioritized replay is for solo runs, got a population of {len(seeds)}")
        return PrioritizedTransitionBuffer(capacity, obs_size, alpha=alpha, beta=beta)
    return TransitionBuffer(capacity, obs_size, seeds)
