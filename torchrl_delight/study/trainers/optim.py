"""The study's optimizer: Adam for a population's stacked parameters, each member its own Adam.

Part of the application, not of the delight-gate library. Each step is one call of
torch's fused Adam kernel (``optim.fused``; else of ``torch.optim.adam.adam``'s
single-tensor loop), without ``torch.optim.Optimizer``'s per-step bookkeeping (profiling
wrapper, hooks, per-parameter state checks) and ``adam``'s own checks, which for these
small networks cost more than the kernel itself.

The kernel, ``torch._fused_adam_``, is a private name of torch's, kept because it pays:
the same step through the public ``torch.optim.adam.adam(fused=True)`` (argument checks,
tensors grouped by device, counts incremented by ``_foreach_add_``) costs about five
times as much for these tensors (a 4-tensor step 260 against 50 us on a loaded machine;
``torch.optim.Adam(fused=True).step()`` 420 against ``MemberAdam.step()``'s 120 us), and
train.py's DQN update 1.14x for one member, 1.03x per member of eight
(``python benchmarks/dqn_update.py --rows adam``, medians of 7 alternated rounds). A torch
release that changes the kernel's signature fails ``tests/test_optim.py``, which compares
every step with ``torch.optim.Adam``'s.
"""

from __future__ import annotations

import torch
from torch.optim.adam import adam as torch_adam


@torch.no_grad()
def clip_member_grad_norms(params: list[torch.Tensor], max_norm: float) -> torch.Tensor:
    """``torch.nn.utils.clip_grad_norm_`` for each member of stacked ``[K, ...]`` parameters
    on its own: member k's gradients (its slices of every parameter) are scaled to a norm
    of at most ``max_norm``, as its solo run's would be. Returns the K norms before clipping."""
    grads = [p.grad for p in params if p.grad is not None]
    # Added in order, not reduced over a stack: a reduction's order would depend on K.
    norms = sum(g.reshape(g.shape[0], -1).square().sum(1) for g in grads).sqrt()
    scale = (max_norm / (norms + 1e-6)).clamp(max=1.0)
    for g in grads:
        g.mul_(scale.reshape(-1, *(1,) * (g.ndim - 1)))
    return norms


def clear_grads(optimizer) -> None:
    """``optimizer.zero_grad()`` (set to None) without its per-call overhead (~30 us here)."""
    for group in optimizer.param_groups:
        for param in group["params"]:
            param.grad = None


# A member's slice of a parameter is stepped as part of the whole stacked tensor only where its
# size is a multiple of this: the fused kernel steps a tensor in SIMD blocks and its last few
# elements one by one, which round differently, so a small slice (a one-output layer's bias)
# would round by its position among the members. Apart, it rounds as in a solo run.
MEMBER_SLICE_MULTIPLE = 64


def _as_kernel_takes(tensors: list[torch.Tensor], apart: list[bool]) -> list[torch.Tensor]:
    """``tensors`` for the whole-tensor step: each whole, or, where ``apart``, one view per member."""
    return [view for tensor, split in zip(tensors, apart) for view in (tensor.unbind(0) if split else (tensor,))]


class MemberAdam:
    """Adam for a population's stacked parameters: each member (index of dim 0) is its own Adam.

    Every parameter is a ``[K, ...]`` tensor holding K members' copies. Each member
    has its own moments and step count, and :meth:`step` updates only the members
    it is told are active, so a member that sits a batch out (finished, or resumed
    from an earlier checkpoint than its neighbours) is left exactly as it was. A
    member's step is Adam's on its own slices (``torch.optim.adam.adam``, fused when
    ``fused``), the same elementwise arithmetic as a solo run's optimizer; when every
    member steps and all have taken the same number of steps (the usual case), one
    call updates the whole stacked tensors.

    Args:
        groups: ``(parameters, learning rate)`` pairs.
        members: K, the size of every parameter's first dimension.
        fused: use torch's fused kernel (else its single-tensor loop).
    """

    def __init__(self, groups, members: int, fused: bool = True, betas=(0.9, 0.999), eps: float = 1e-8):
        self.groups = [(list(params), float(lr)) for params, lr in groups]
        self.members, self.fused, self.betas, self.eps = members, fused, betas, eps
        self.exp_avg = {}
        self.exp_avg_sq = {}
        self.counts = [0] * members  # steps taken, per member
        self.lr_scale = 1.0  # every group's learning rate times this (a schedule, e.g. PPO's annealing)
        for params, _ in self.groups:
            for param in params:
                if param.shape[0] != members:
                    raise ValueError(f"every parameter must lead with the {members} members, got shape {tuple(param.shape)}")
                self.exp_avg[param] = torch.zeros_like(param, memory_format=torch.contiguous_format)
                self.exp_avg_sq[param] = torch.zeros_like(param, memory_format=torch.contiguous_format)
        # Every member at once: each group's tensors as the kernel takes them, a small parameter's
        # as one view per member (MEMBER_SLICE_MULTIPLE); the views follow in-place updates.
        self._whole = [self._whole_tensors(params) for params, _ in self.groups]

    def _whole_tensors(self, params: list) -> tuple[list[bool], list, list, list]:
        apart = [(p.numel() // self.members) % MEMBER_SLICE_MULTIPLE != 0 for p in params]
        return (
            apart,
            _as_kernel_takes([p.detach() for p in params], apart),
            _as_kernel_takes([self.exp_avg[p] for p in params], apart),
            _as_kernel_takes([self.exp_avg_sq[p] for p in params], apart),
        )

    @property
    def param_groups(self) -> list[dict]:
        """The groups in ``torch.optim``'s shape (so :func:`clear_grads` serves both)."""
        return [{"params": params, "lr": lr} for params, lr in self.groups]

    @torch.no_grad()
    def step(self, active: list[bool] | None = None) -> None:
        if active is not None and len(active) != self.members:
            raise ValueError(f"active must give one flag per member ({self.members}), got {len(active)}")
        members = [k for k in range(self.members) if active is None or active[k]]
        if not members:
            return
        counts = self.counts
        whole = len(members) == self.members and min(counts) == max(counts)
        for (params, lr), (apart, whole_params, exp_avgs, exp_avg_sqs) in zip(self.groups, self._whole):
            if whole:  # the whole tensors, in one call
                grads = _as_kernel_takes([p.grad for p in params], apart)
                steps = [torch.tensor(float(counts[0] + 1))] * len(grads)
                self._adam(whole_params, grads, exp_avgs, exp_avg_sqs, steps, lr=lr * self.lr_scale)
                continue
            after = {k: torch.tensor(float(counts[k] + 1)) for k in members}
            tensors = [(p[k], p.grad[k], self.exp_avg[p][k], self.exp_avg_sq[p][k], after[k]) for p in params for k in members]
            self._adam(*(list(column) for column in zip(*tensors)), lr=lr * self.lr_scale)
        for k in members:
            counts[k] += 1

    def _adam(self, params, grads, exp_avgs, exp_avg_sqs, steps, lr: float) -> None:
        """Adam's update of ``params`` given the step counts after it (tensors, read, not incremented).

        Fused: torch's fused kernel itself, which is what ``torch.optim.adam.adam(fused=True)``
        calls after checks and grouping by device that cost these small networks four
        times the kernel. Otherwise torch's single-tensor loop, given the counts before.
        """
        if self.fused:
            torch._fused_adam_(
                params, grads, exp_avgs, exp_avg_sqs, [], steps, lr=lr, beta1=self.betas[0], beta2=self.betas[1],
                weight_decay=0.0, eps=self.eps, amsgrad=False, maximize=False,
            )
            return
        torch_adam(
            params, grads, exp_avgs, exp_avg_sqs, [], [step - 1 for step in steps], foreach=False, fused=None,
            amsgrad=False, beta1=self.betas[0], beta2=self.betas[1], lr=lr, weight_decay=0.0, eps=self.eps, maximize=False,
        )

    def member_state(self, k: int) -> dict:
        """Member k's moments and step count, as tensors (checkpointed with its run)."""
        params = [p for group, _ in self.groups for p in group]
        return {
            "exp_avg": [self.exp_avg[p][k].clone() for p in params],
            "exp_avg_sq": [self.exp_avg_sq[p][k].clone() for p in params],
            "step": torch.tensor(self.counts[k]),
        }

    def load_member_state(self, k: int, state: dict) -> None:
        params = [p for group, _ in self.groups for p in group]
        for p, exp_avg, exp_avg_sq in zip(params, state["exp_avg"], state["exp_avg_sq"]):
            self.exp_avg[p][k].copy_(exp_avg)
            self.exp_avg_sq[p][k].copy_(exp_avg_sq)
        self.counts[k] = int(state["step"])
