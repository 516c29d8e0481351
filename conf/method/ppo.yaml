# PPO, the reference a user of continuous control would pick: TorchRL's ClipPPOLoss with its
# GAE, unchanged, at TorchRL's PPO MuJoCo settings (sota-implementations/ppo,
# config_mujoco.yaml: Schulman et al. 2017's): 2048-step rollouts, 10 epochs of 64-sample
# minibatches (320 gradient steps a rollout), Adam at 3e-4 annealed to 0, clip 0.2, critic
# weight 0.25, no entropy bonus; gradients clipped to norm 0.5 (CleanRL's and TorchRL's Atari
# setting). The networks are the study's (env.hidden), shared with the dpg/reinforce arms.
# A task may set its own PPO-loop settings in an env.ppo block (the discrete tasks do: CleanRL's
# classic-control ppo.py, conf/env/cartpole.yaml); each value below falls back to the MuJoCo one.
name: ppo
family: ppo
gate: none                 # no delight gate (the report reads PPO as an ungated arm)
rollout_steps: ${oc.select:env.ppo.rollout_steps,2048}
epochs: ${oc.select:env.ppo.epochs,10}
minibatch_size: ${oc.select:env.ppo.minibatch_size,64}
lr: ${oc.select:env.ppo.lr,3.0e-4}
anneal_lr: true
gae_lambda: ${oc.select:env.ppo.gae_lambda,0.95}
clip_epsilon: ${oc.select:env.ppo.clip_epsilon,0.2}
critic_coef: ${oc.select:env.ppo.critic_coef,0.25}
entropy_coef: ${oc.select:env.ppo.entropy_coef,0.0}   # > 0: ClipPPOLoss's loss_entropy is minimised too
loss_critic_type: l2
normalize_advantage: true
max_grad_norm: 0.5
