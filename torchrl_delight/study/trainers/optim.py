"""The study's optimizer: fused Adam with a step that skips ``torch.optim``'s per-call bookkeeping.

Part of the application, not of the delight-gate library: it calls torch's private
ops ``torch._fused_adam_`` and ``torch._foreach_add_``, whose signatures torch may
change in any release, and it is tested only against the pinned torch (2.14.x,
``constraints.txt``). ``optim.fused=false`` trains with ``torch.optim.Adam`` instead.

For a small network, ``torch.optim.Adam(fused=True).step()`` spends most of its
time in Python around one fused kernel: the profiling wrapper and hook loops,
per-parameter state checks, grouping tensors by device and dtype. Inside a DQN
loop that takes one step per env step, this was the largest single cost of an
update here (``python benchmarks/profile_steps.py``).
"""

from __future__ import annotations

import torch
from torch.optim import Adam, Optimizer
from torch.optim import adam as _adam_module
from torch.optim import optimizer as _optimizer_module


class LeanAdam(Adam):
    """``torch.optim.Adam(fused=True)`` whose ``step()`` calls the fused kernel directly.

    It depends on torch's private ``torch._fused_adam_`` op and is covered only for
    the pinned torch range (2.14.x); see the module docstring.

    The parameters, state and ``state_dict`` are those of ``torch.optim.Adam`` with
    ``fused=True``, and every step gives bitwise the same parameters. Where the
    direct call would skip something, the step is ``Adam``'s own: on the first
    step (it creates the state), with a closure, with step hooks registered (on this
    optimizer or globally), under the profiler, with a ``GradScaler``, and for
    groups using ``amsgrad``, ``capturable``, ``decoupled_weight_decay``, a tensor
    learning rate, sparse gradients or parameters of mixed devices or dtypes. A CUDA
    graph capture of the direct step is refused, as Adam refuses one without
    ``capturable``. A state saved by an unfused Adam is loaded as fused.

    Args:
        params: parameters or parameter groups, as for ``torch.optim.Adam``.
        *args, **kwargs: ``torch.optim.Adam``'s options (``lr``, ``betas``, ...), except
            ``fused`` and ``foreach``.

    Examples:
        >>> import torch
        >>> from torchrl_delight.study.trainers.optim import LeanAdam
        >>> net = torch.nn.Linear(4, 2)
        >>> optimizer = LeanAdam(net.parameters(), lr=1e-3)
        >>> net(torch.randn(8, 4)).square().mean().backward()
        >>> optimizer.step()
        >>> sorted(optimizer.state_dict()["state"][0])
        ['exp_avg', 'exp_avg_sq', 'step']
    """

    def __init__(self, params, *args, **kwargs):
        for option, allowed in (("fused", (None, True)), ("foreach", (None, False))):
            value = kwargs.pop(option, None)
            if value not in allowed:
                raise ValueError(f"LeanAdam is always fused; got {option}={value!r}")
        super().__init__(params, *args, fused=True, **kwargs)

    def load_state_dict(self, state_dict) -> None:
        """Adam's ``load_state_dict``; a state saved by an unfused Adam is made fused again.

        Loading takes the saved groups' options, ``fused`` included, and leaves an
        unfused Adam's step counters on the CPU; the fused kernel wants them beside
        their parameters, as float32.
        """
        super().load_state_dict(state_dict)
        for group in self.param_groups:
            group["fused"], group["foreach"] = True, None
            for param in group["params"]:
                param_state = self.state.get(param)
                if param_state and "step" in param_state:
                    param_state["step"] = torch.as_tensor(param_state["step"], dtype=torch.float32, device=param.device)

    def step(self, closure=None):
        work = None if closure is not None else self._direct_work()
        if work is None:
            return _adam_step(self, closure)
        self._accelerator_graph_capture_health_check()  # refuses a CUDA graph capture, as Adam's step does
        with torch.no_grad():
            for group, params, grads, exp_avgs, exp_avg_sqs, steps in work:
                torch._foreach_add_(steps, 1)
                beta1, beta2 = group["betas"]
                torch._fused_adam_(
                    params, grads, exp_avgs, exp_avg_sqs, [], steps,
                    amsgrad=False, lr=group["lr"], beta1=beta1, beta2=beta2,
                    weight_decay=group["weight_decay"], eps=group["eps"], maximize=group["maximize"],
                    grad_scale=None, found_inf=None,
                )
        return None

    # Optimizer.__init__ wraps a class's step in its hook-and-profile wrapper unless
    # it is marked as wrapped; this step runs that wrapper itself when it is needed.
    step.hooked = True

    def _direct_work(self) -> list | None:
        """Per group: the tensor lists for the fused kernel, or None where Adam's own step must run."""
        if (
            _optimizer_module._global_optimizer_pre_hooks
            or _optimizer_module._global_optimizer_post_hooks
            or self._optimizer_step_pre_hooks
            or self._optimizer_step_post_hooks
            or getattr(self, "grad_scale", None) is not None
            or getattr(self, "found_inf", None) is not None
            or torch.autograd._profiler_enabled()
        ):
            return None
        work, state = [], self.state
        for group in self.param_groups:
            if (
                group["amsgrad"]
                or group["capturable"]
                or group["differentiable"]
                or group["decoupled_weight_decay"]
                or not group["fused"]
                or isinstance(group["lr"], torch.Tensor)
            ):
                return None
            params, grads, exp_avgs, exp_avg_sqs, steps = [], [], [], [], []
            for param in group["params"]:
                grad = param.grad
                if grad is None:
                    continue
                param_state = state.get(param)
                if not param_state or grad.is_sparse:
                    return None
                params.append(param)
                grads.append(grad)
                exp_avgs.append(param_state["exp_avg"])
                exp_avg_sqs.append(param_state["exp_avg_sq"])
                steps.append(param_state["step"])
            if params:
                device, dtype = params[0].device, params[0].dtype
                if any(p.device != device or p.dtype != dtype for p in params):
                    return None
                work.append((group, params, grads, exp_avgs, exp_avg_sqs, steps))
        return work


def _adam_step(optimizer: Adam, closure):
    """``torch.optim.Adam``'s step, with the hooks and profiling ``Optimizer`` wraps it in."""
    step = Adam.step
    if not getattr(step, "hooked", False):  # Adam.step is wrapped once an Adam has been built
        step = Optimizer.profile_hook_step(step)
    return step(optimizer, closure)


def make_adam(groups: list[tuple[list, float]], fused: bool) -> torch.optim.Adam:
    """Adam over ``(parameters, learning rate)`` groups; fused: :class:`LeanAdam`, else torch's default."""
    param_groups = [{"params": list(p), "lr": lr} for p, lr in groups]
    # Fused: one kernel per step for all tensors, called without torch.optim's per-step overhead.
    return LeanAdam(param_groups) if fused else torch.optim.Adam(param_groups)


def clear_grads(optimizer: torch.optim.Optimizer) -> None:
    """``optimizer.zero_grad()`` (set to None) without its per-call overhead (~30 us here)."""
    for group in optimizer.param_groups:
        for param in group["params"]:
            param.grad = None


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
        groups: ``(parameters, learning rate)`` pairs, as for :func:`make_adam`.
        members: K, the size of every parameter's first dimension.
        fused: use torch's fused kernel (else its single-tensor loop).
    """

    def __init__(self, groups, members: int, fused: bool = True, betas=(0.9, 0.999), eps: float = 1e-8):
        self.groups = [(list(params), float(lr)) for params, lr in groups]
        self.members, self.fused, self.betas, self.eps = members, fused, betas, eps
        self.exp_avg = {}
        self.exp_avg_sq = {}
        self.counts = [0] * members  # steps taken, per member
        for params, _ in self.groups:
            for param in params:
                if param.shape[0] != members:
                    raise ValueError(f"every parameter must lead with the {members} members, got shape {tuple(param.shape)}")
                self.exp_avg[param] = torch.zeros_like(param, memory_format=torch.contiguous_format)
                self.exp_avg_sq[param] = torch.zeros_like(param, memory_format=torch.contiguous_format)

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
        for params, lr in self.groups:
            if whole:  # one slice: all of it
                tensors = [(p, p.grad, self.exp_avg[p], self.exp_avg_sq[p], counts[0]) for p in params]
            else:
                tensors = [
                    (p[k], p.grad[k], self.exp_avg[p][k], self.exp_avg_sq[p][k], counts[k]) for p in params for k in members
                ]
            param, grad, exp_avg, exp_avg_sq, count = zip(*tensors)
            # Adam reads the step count from a tensor and increments it; the counts are kept in self.counts.
            steps = [torch.tensor(float(c)) for c in count]
            _adam_module.adam(
                list(param), list(grad), list(exp_avg), list(exp_avg_sq), [], steps,
                foreach=False, fused=self.fused or None, amsgrad=False, beta1=self.betas[0], beta2=self.betas[1],
                lr=lr, weight_decay=0.0, eps=self.eps, maximize=False,
            )
        for k in members:
            counts[k] += 1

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
