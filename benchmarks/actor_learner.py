"""Env steps a second of the actor-learner loop's backends, and the learner's updates a second.

    python benchmarks/actor_learner.py                         # every row below
    python benchmarks/actor_learner.py --rows collection       # the backends only
    python benchmarks/actor_learner.py --rows learner          # the learner only
    python benchmarks/actor_learner.py --repeats 1 --batches 3 # a smoke run

**Collection** (``--rows collection``): the actors of ``torchrl_delight/study/actors/backends.py``
on CartPole-v1 and DM Control cheetah-run (the study's suite wrapper), each contender
``inline``, ``process`` or ``ray`` with 1, 2 and 4 actors. Every contender collects the same
total frames a batch (``--frames`` 400: 1 actor 400, 2 actors 200 each, 4 actors 100 each), so
the fair comparison is with ``inline`` with 1 actor (one TorchRL ``Collector`` in this
process, through the actors' wrapper), and the baseline is the plainest version of that: a
TorchRL ``Collector`` of the bare policy, its weights pushed by ``update_policy_weights_``. A batch
is what the loop does: push every actor the weights, then collect; the learner itself is left
out. Each repeat times ``--batches`` rounds of one batch of every contender in turn (after
one untimed batch; the order flipped every round); the figure is the median batch, as env steps a
second and as ratios to the baseline and to ``inline`` with 1 actor. All contenders of a task stay up while it is
measured (their workers wait idle on a pipe while the others run); start-up (building
the actors and their first batch) is timed once, apart, and the push's share of a batch
is given beside it. Ray's cost per batch is the median
batch of ``ray`` less that of ``process`` with as many actors.

**Learner** (``--rows learner``): one learner update of the actor-learner loop
(``learner_losses`` + backward + Adam, as ``train.py`` runs it) on a fixed batch of
``env=digits`` and ``env=reverse`` with ``method=async_dg``, in updates a second (median of
``--repeats`` rounds of ``--updates`` updates).

``--step-wait-ms W`` makes every environment step also wait ``W`` ms without using a core
(a simulator elsewhere, or I/O; under ``collection_wait`` in the results): the actors'
overlap then shows even when the cores are busy.

Results go to ``benchmarks/actor_learner.json``. One torch thread per process.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(HERE))

from benchmark_args import Parser, count, json_out, measured  # noqa: E402

BACKENDS = ("inline", "process", "ray")
ACTORS = (1, 2, 4)
TASKS = ("cartpole", "cheetah_run")


def make_cartpole():
    from torchrl.envs import GymEnv

    return GymEnv("CartPole-v1", categorical_action_encoding=True)


def make_cheetah_run():
    import torchrl_delight.study.envs  # noqa: F401  (registers the suite's Gymnasium ids)
    from torchrl.envs import DoubleToFloat, GymEnv, TransformedEnv

    return TransformedEnv(GymEnv("dm_control/cheetah-run-v0"), DoubleToFloat())  # the suite's observations are float64


def make_policy(task: str):
    """A 64-unit MLP actor: softmax over CartPole's 2 actions, a tanh-Gaussian on cheetah-run's 6."""
    import torch
    from tensordict.nn import AddStateIndependentNormalScale, TensorDictModule, TensorDictSequential
    from torch import nn
    from torchrl.modules import MLP, ProbabilisticActor, TanhNormal

    torch.manual_seed(0)
    if task == "cartpole":
        logits = TensorDictModule(MLP(in_features=4, out_features=2, num_cells=[64], activation_class=nn.ReLU),
                                  ["observation"], ["logits"])
        return ProbabilisticActor(logits, in_keys=["logits"], out_keys=["action"],
                                  distribution_class=torch.distributions.Categorical, return_log_prob=True)
    mean = TensorDictModule(MLP(in_features=17, out_features=6, num_cells=[64], activation_class=nn.ReLU),
                            ["observation"], ["loc"])
    scale = TensorDictModule(AddStateIndependentNormalScale(6), ["loc"], ["loc", "scale"])
    return ProbabilisticActor(TensorDictSequential(mean, scale), in_keys=["loc", "scale"], out_keys=["action"],
                              distribution_class=TanhNormal,
                              distribution_kwargs={"low": -torch.ones(6), "high": torch.ones(6)}, return_log_prob=True)


MAKE_ENV = {"cartpole": make_cartpole, "cheetah_run": make_cheetah_run}


class Waiting:
    """``MAKE_ENV[task]`` whose every step also waits ``ms`` milliseconds without using a core
    (``--step-wait-ms``: a simulator elsewhere, or I/O): whether actors overlap their steps
    shows even when every core is busy."""

    def __init__(self, task: str, ms: float):
        self.task, self.ms = task, ms

    def __call__(self):
        from torchrl.envs import Transform

        class Wait(Transform):
            def _step(self, tensordict, next_tensordict, wait=self.ms / 1e3):
                time.sleep(wait)
                return next_tensordict

            def _reset(self, tensordict, tensordict_reset):
                return tensordict_reset

        return MAKE_ENV[self.task]().append_transform(Wait())


def step_wait(text: str) -> float:
    """Milliseconds an env step also waits: a number in [0, 1000]."""
    try:
        value = float(text)
    except ValueError:
        value = None
    if value is None or not 0 <= value <= 1000:
        raise argparse.ArgumentTypeError(f"{text} is not allowed: must be a number in [0, 1000]")
    return value


def label(backend: str, actors: int) -> str:
    if backend == "collector":
        return "TorchRL Collector, the plain policy (baseline)"
    return f"{backend}, {actors} actor{'s' if actors > 1 else ''}"


class PlainCollector:
    """The baseline: one TorchRL ``Collector`` of the plain policy in this process, its
    weights pushed by ``update_policy_weights_`` (no actor wrapper, versions or seeds)."""

    def __init__(self, make_env, policy, frames: int):
        import copy

        from torchrl.collectors import Collector

        self.collector = Collector(make_env(), copy.deepcopy(policy), frames_per_batch=frames, total_frames=-1,
                                   auto_register_policy_transforms=False)
        self.iterator = iter(self.collector)

    def push(self, weights, version):
        self.collector.update_policy_weights_(weights)

    def collect(self):
        return next(self.iterator)

    def shutdown(self):
        self.collector.shutdown()


def measure_collection(task: str, frames: int, batches: int, repeats: int, backends=BACKENDS, actor_counts=ACTORS,
                       wait_ms: float = 0.0) -> dict:
    import torch
    from tensordict import TensorDict

    from torchrl_delight.study.actors import make_actors

    policy = make_policy(task)
    weights = TensorDict.from_module(policy).detach().clone()
    make_env = Waiting(task, wait_ms) if wait_ms else MAKE_ENV[task]
    contenders, startup = {}, {}
    try:
        start = time.perf_counter()
        contenders[("collector", 1)] = actors = PlainCollector(make_env, policy, frames)
        actors.push(weights, 0)
        actors.collect()
        startup[("collector", 1)] = time.perf_counter() - start
        for backend in backends:
            for n in actor_counts:
                start = time.perf_counter()
                actors = make_actors(backend, make_env, policy, actors=n, frames_per_batch=frames // n, seed=0)
                actors.push(weights, 0)
                first = actors.collect()
                assert first.numel() == frames, (backend, n, first.shape)
                startup[(backend, n)] = time.perf_counter() - start
                contenders[(backend, n)] = actors
        seconds = {key: [] for key in contenders}
        pushes = {key: [] for key in contenders}
        order = list(contenders)
        version = 0
        for round_ in range(repeats * batches):  # one batch of each contender a round: load shifts reach all alike
            for key in order if round_ % 2 == 0 else reversed(order):
                actors = contenders[key]
                version += 1
                start = time.perf_counter()
                actors.push(weights, version)
                pushed = time.perf_counter()
                batch = actors.collect()
                seconds[key].append(time.perf_counter() - start)
                pushes[key].append(pushed - start)
                assert key[0] == "collector" or int(batch["policy_version"].min()) == version
    finally:
        for actors in contenders.values():
            actors.shutdown()
    baseline = statistics.median(seconds[("collector", 1)])
    inline = statistics.median(seconds[("inline", 1)]) if ("inline", 1) in seconds else None
    rows = []
    for (backend, n), samples in seconds.items():
        median = statistics.median(samples)
        row = {"task": task, "backend": backend, "actors": n, "frames_per_batch": frames,
               "batch_ms": 1e3 * median, "push_ms": 1e3 * statistics.median(pushes[(backend, n)]),
               "steps_per_s": frames / median, "speedup": baseline / median,
               "speedup_over_inline": None if inline is None else inline / median,
               "startup_s": startup[(backend, n)], "samples_ms": [1e3 * s for s in samples]}
        if backend == "ray" and ("process", n) in seconds:
            row["ray_cost_per_batch_ms"] = 1e3 * (median - statistics.median(seconds[("process", n)]))
        rows.append(row)
    del torch
    return {"task": task, "step_wait_ms": wait_ms, "rows": rows}


def print_collection(result: dict) -> None:
    waits = f", each step waiting {result['step_wait_ms']:g} ms" if result["step_wait_ms"] else ""
    print(f"\n| {result['task']}{waits}: contender | env steps/s | x TorchRL Collector | x inline, 1 actor | batch (ms) "
          "| of which the push (ms) | Ray's cost a batch (ms) | start-up (s) |\n|---|---|---|---|---|---|---|---|")
    for row in result["rows"]:
        ray_cost, over_inline = row.get("ray_cost_per_batch_ms"), row["speedup_over_inline"]
        print(f"| {label(row['backend'], row['actors'])} | {row['steps_per_s']:,.0f} | {row['speedup']:.2f} "
              f"| {'' if over_inline is None else f'{over_inline:.2f}'} | {row['batch_ms']:.1f} | {row['push_ms']:.1f} "
              f"| {'' if ray_cost is None else f'{ray_cost:+.1f}'} | {row['startup_s']:.1f} |")


def parse_args(argv=None) -> argparse.Namespace:
    parser = Parser(prog="actor_learner.py", description=__doc__)
    parser.add_argument("--rows", choices=["all", "collection", "learner"], default="all")
    parser.add_argument("--tasks", nargs="+", choices=TASKS, default=list(TASKS))
    parser.add_argument("--backends", nargs="+", choices=BACKENDS, default=list(BACKENDS))
    parser.add_argument("--frames", type=count, default=400, help="frames a batch, all actors together")
    parser.add_argument("--batches", type=count, default=10, help="timed batches a contender a repeat")
    parser.add_argument("--updates", type=count, default=50, help="timed learner updates a repeat")
    parser.add_argument("--repeats", type=count, default=3)
    parser.add_argument("--step-wait-ms", type=step_wait, default=0.0,
                        help="every env step also waits this long, using no core (results under collection_wait)")
    parser.add_argument("--out", type=json_out, default=HERE / "actor_learner.json")
    args = parser.parse_args(argv)
    if args.frames % max(ACTORS):
        parser.error(f"--frames={args.frames} is not allowed: must be a multiple of {max(ACTORS)} (every actor count shares it)")
    return args


def main(argv=None) -> None:
    """Each section written (a task's collection, the learner) carries its own ``"measured"``: the
    JSON gathers sections from several invocations."""
    args = parse_args(argv)
    stamp = measured("actor_learner.py", argv)  # the commit it starts at

    import torch

    torch.set_num_threads(1)
    results = json.loads(args.out.read_text()) if args.out.exists() else {}
    if args.rows in ("all", "collection"):
        if "ray" in args.backends:
            import ray

            # One local Ray for every contender (each Ray actor reserves a CPU: logical ones here).
            ray.init(num_cpus=2 * max(ACTORS) + 2, include_dashboard=False, log_to_driver=False)
        collection = results.setdefault("collection_wait" if args.step_wait_ms else "collection", {})
        for task in args.tasks:
            result = measure_collection(task, args.frames, args.batches, args.repeats, backends=args.backends,
                                        wait_ms=args.step_wait_ms)
            result.update(batches=args.batches, repeats=args.repeats, measured=stamp)
            collection[task] = result
            print_collection(result)
            args.out.write_text(json.dumps(results, indent=2) + "\n")
    if args.rows in ("all", "learner"):
        results["learner"] = learner = {**measure_learner(args.updates, args.repeats), "measured": stamp}
        print_learner(learner)
    args.out.write_text(json.dumps(results, indent=2) + "\n")


LEARNER_TASKS = ("digits", "reverse")


def learner_setup(env: str):
    """train.py's task, acting policy and optimiser for ``env=<env> method=async_dg`` (seed 0)."""
    import torch
    from throughput import job_config

    from torchrl_delight.study.envs import describe_env
    from torchrl_delight.study.trainers import actor_learner

    cfg = job_config([f"env={env}", "method=async_dg", "seed=0"])
    torch.manual_seed(0)
    info = describe_env(cfg.env)
    task = actor_learner.make_task(cfg, info)
    groups = [(task.policy.parameters(), cfg.env.lr_policy)]
    if task.critic is not None:
        groups.append((task.critic.parameters(), cfg.env.lr_value))
    optimizer = torch.optim.Adam([{"params": list(params), "lr": float(lr)} for params, lr in groups])
    return cfg, task, actor_learner.acting_policy(task, 0.0), optimizer


def learner_update(cfg, task, optimizer, batch, version: int) -> None:
    """One update as the loop makes it: the method's losses, backward, Adam."""
    from torchrl_delight.study.trainers.actor_learner import learner_losses

    losses = learner_losses(task, cfg.method, batch, version, float(cfg.env.gamma), float(cfg.eta), None)
    optimizer.zero_grad(set_to_none=True)
    (losses.actor + losses.critic).backward()
    optimizer.step()


def measure_learner(updates: int, repeats: int) -> dict:
    """Updates a second of the learner alone (on one fixed batch) and of the whole loop on
    ``inline`` with 1 actor (push, collect, update), interleaved, medians over repeats."""
    from tensordict import TensorDict

    from torchrl_delight.study.actors import make_actors

    rows = []
    for env in LEARNER_TASKS:
        cfg, task, acting, optimizer = learner_setup(env)
        template = TensorDict.from_module(acting).detach().clone()
        with make_actors("inline", task.make_env, acting, actors=1, frames_per_batch=task.frames_per_batch, seed=0) as actors:
            batch = actors.collect()
            learner_update(cfg, task, optimizer, batch.clone(), 0)  # warm-up
            alone, loop, version = [], [], 0
            for round_ in range(repeats):
                for contender in ("learner", "loop") if round_ % 2 == 0 else ("loop", "learner"):
                    start = time.perf_counter()
                    for _ in range(updates):
                        version += 1
                        if contender == "learner":
                            learner_update(cfg, task, optimizer, batch.clone(), version)
                        else:
                            pushed = template.clone()
                            pushed.set("policy", TensorDict.from_module(task.policy).detach())
                            actors.push(pushed, version)
                            learner_update(cfg, task, optimizer, actors.collect(), version)
                    (alone if contender == "learner" else loop).append(updates / (time.perf_counter() - start))
        rows.append({"env": env, "frames_per_update": int(batch.numel()), "learner_updates_per_s": statistics.median(alone),
                     "loop_updates_per_s": statistics.median(loop), "samples_learner": alone, "samples_loop": loop})
    return {"method": "async_dg", "updates": updates, "repeats": repeats, "rows": rows}


def print_learner(result: dict) -> None:
    print(f"\n| env (method={result['method']}) | transitions an update | learner updates/s | whole loop, inline, "
          "1 actor: updates/s |\n|---|---|---|---|")
    for row in result["rows"]:
        print(f"| {row['env']} | {row['frames_per_update']} | {row['learner_updates_per_s']:.1f} | {row['loop_updates_per_s']:.1f} |")


if __name__ == "__main__":
    main()
