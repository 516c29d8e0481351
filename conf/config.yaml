# python train.py [env=...] [method=...] [seed=...] [eta=...] [episodes=...]
defaults:
  - env: cartpole
  - method: dpg
  - override hydra/sweeper: population   # Hydra's basic sweeper, with population.size
  - _self_

seed: 0
eta: 1.0                 # gate temperature (the study fixes 1.0)
episodes: null           # null: the task's own budget (the study's Table 2)
env_steps: null          # null: the task's own step budget, if it has one; training stops at whichever budget comes first
updates: null            # the actor-learner loop (method=async_*): its budget in learner updates; null: the task's env.learner_updates
episodes_per_batch: 1    # policy-gradient methods: complete episodes per update, stepped side by side
collector: fast          # fast: plain Gymnasium stepping, TorchRL batches | torchrl: TorchRL's Collector + GymEnv
device: cpu
threads: 1               # torch threads per run; one is fastest for these small networks
optim:
  fused: true            # torch's fused Adam kernel (false: its single-tensor loop); each member its own Adam state
buffer:                  # DQN methods only
  size: 10000
  batch_size: 64
  prioritized: false
  alpha: 0.6
  beta: 0.4
actors:                  # the actor-learner loop only (method=async_*; docs/training.md): each friction off by default
  backend: inline        # inline: in this process | process: TorchRL's multi-process collectors | ray: Collector(backend="ray")
  n: 1                   # actors; each batch holds one rollout of each
  lag: 0                 # D: actors act with the learner's weights of D updates ago ...
  lag_mode: fixed        # ... fixed | uniform: D drawn from [0, lag] for each actor's batch
  buggy: 0.0             # the chance that an actor's batch comes from a broken actor (the landmine action, all zeros)
  reward_noise: 0.0      # the chance that a transition's reward becomes a fair coin in {0, 1}
  discovery: 0.0         # env=reverse: the chance that an answer is replaced by the correct reversal
  landmines: 0.0         # env=digits|reverse: the chance that an answer is replaced by the landmine (all zeros)
  injected_prob: null    # a discovered or landmine answer recorded with this probability a token (null: its policy's)
  bits: null             # the actors' weights quantised to this many bits (1-16); null: full precision
  exclude_broken: none   # a diagnostic: the learner, told which answers are broken, leaves them out of the group mean
                         # (baseline), of the loss (loss) or of both (both); none: it is not told
  asynchronous: false    # process | ray: each actor's batch as it is ready, the lag natural (measured, not set)
  ray_address: null      # ray: a running cluster's address (null: RAY_ADDRESS, else a local ray.init())
logger: csv              # csv: metrics.csv only | tensorboard: metrics.csv plus TensorBoard events
progress: true           # a bar on a terminal, plain lines otherwise
checkpoint_every: 100    # episodes; 0 disables checkpoints
resume: false            # false: new run | true: continue the run in this directory | auto: finish it if needed
population:
  size: 1                # sweeps (-m): up to this many runs trained together in one process
  group: null            # set by the population sweeper: the group of runs this job trains ...
  manifest: null         # ... listed in this file

hydra:
  run:
    dir: outputs/${env.name}/${method.name}/${now:%Y-%m-%d_%H-%M-%S}
  sweep:
    dir: multirun/${now:%Y-%m-%d_%H-%M-%S}
    subdir: ${hydra:job.override_dirname}
  job:
    config:
      override_dirname:
        # Options that do not change what a run computes stay out of its directory name,
        # so a sweep rerun with resume=auto finds its runs again.
        exclude_keys: [resume, progress, threads, logger, checkpoint_every, hydra.launcher.n_jobs,
                       population.size, population.group, population.manifest, actors.ray_address]
