"""Replay buffers that hand the loss TorchRL-layout batches.

:class:`TransitionBuffer` is a uniform ring buffer written one transition at a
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

    Built without TensorDict's per-entry checks (half the cost of a checked build on
    the per-update path); the layout is fixed and known to be consistent.
    """
    shape = torch.Size([batch_size] if isinstance(batch_size, int) else batch_size)
    nested: dict = {}
    for key, tensor in flat.items():
        node = nested
        for part in key[:-1]:
            node = node.setdefault(part, {})
        node[key[-1]] = tensor
    return _build(nested, shape)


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
    """Uniform ring buffer of ``(s, a, r, s', terminated, truncated)`` transitions."""

    prioritized = False

    def __init__(self, capacity: int, obs_size: int):
        self.capacity = int(capacity)
        self._arrays = {
            key: np.zeros((self.capacity, *shape), dtype=dtype) for key, (shape, dtype) in transition_layout(obs_size).items()
        }
        # Tensor views of the same memory: writes go through numpy, sampling through torch.
        self._tensors = {key: torch.from_numpy(array) for key, array in self._arrays.items()}
        self._cursor = 0
        self._size = 0

    def __len__(self) -> int:
        return self._size

    def add(self, obs, action, reward, next_obs, terminated, truncated) -> None:
        i = self._cursor
        arrays = self._arrays
        arrays[("observation",)][i] = obs
        arrays[("action",)][i] = action
        arrays[("next", "observation")][i] = next_obs
        arrays[("next", "reward")][i] = reward
        arrays[("next", "done")][i] = terminated or truncated
        arrays[("next", "terminated")][i] = terminated
        arrays[("next", "truncated")][i] = truncated
        self._cursor = (i + 1) % self.capacity
        self._size = min(self._size + 1, self.capacity)

    def extend(self, batch: TensorDictBase) -> None:
        """Add a TorchRL batch of transitions (e.g. from a ``Collector``)."""
        for t in range(batch.shape[0]):
            row = batch[t]
            self.add(
                row["observation"].numpy(),
                int(row["action"]),
                row["next", "reward"].numpy(),
                row["next", "observation"].numpy(),
                bool(row["next", "terminated"]),
                bool(row["next", "truncated"]),
            )

    def sample(self, batch_size: int) -> TensorDictBase:
        index = torch.randint(self._size, (batch_size,))
        return nested_tensordict({key: tensor.index_select(0, index) for key, tensor in self._tensors.items()}, batch_size)

    def update_priority(self, batch: TensorDictBase) -> None:
        """Uniform sampling: nothing to update."""

    def state_dict(self) -> dict:
        """The stored transitions as tensors (a checkpoint is loaded weights-only), cursor and size."""
        return {"arrays": {"/".join(k): v[: self._size].clone() for k, v in self._tensors.items()},
                "cursor": self._cursor, "size": self._size}

    def load_state_dict(self, state: dict) -> None:
        for key, tensor in self._tensors.items():
            stored = state["arrays"]["/".join(key)]
            tensor[: len(stored)] = torch.as_tensor(stored)
        self._cursor, self._size = state["cursor"], state["size"]


# The prioritized sampler's trees of priorities (sums and minima over the leaves).
SEGMENT_TREES = ("_sum_tree", "_min_tree")


class PrioritizedTransitionBuffer:
    """TorchRL's ``TensorDictPrioritizedReplayBuffer`` behind :class:`TransitionBuffer`'s interface.

    The loss writes ``td_error`` into the sampled batch; :meth:`update_priority` passes
    it back to the sampler, and the batch's ``priority_weight`` reaches the loss as
    importance weights.
    """

    prioritized = True

    def __init__(self, capacity: int, obs_size: int, alpha: float = 0.6, beta: float = 0.4):
        self.capacity = int(capacity)
        self._buffer = TensorDictPrioritizedReplayBuffer(
            alpha=alpha, beta=beta, storage=LazyTensorStorage(self.capacity), priority_key="td_error"
        )

    def __len__(self) -> int:
        return len(self._buffer)

    def add(self, obs, action, reward, next_obs, terminated, truncated) -> None:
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

    def extend(self, batch: TensorDictBase) -> None:
        self._buffer.extend(batch.select(*[k for k in transition_layout(1)], strict=False))

    def sample(self, batch_size: int) -> TensorDictBase:
        return self._buffer.sample(batch_size)

    def update_priority(self, batch: TensorDictBase) -> None:
        self._buffer.update_tensordict_priority(batch)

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


def make_buffer(capacity: int, obs_size: int, prioritized: bool = False, alpha: float = 0.6, beta: float = 0.4):
    if prioritized:
        return PrioritizedTransitionBuffer(capacity, obs_size, alpha=alpha, beta=beta)
    return TransitionBuffer(capacity, obs_size)
