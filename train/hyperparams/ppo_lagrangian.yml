# PPO-Lagrangian hyperparameters (fts_gym.training.lagrangian.PPOLagrangian), rl-zoo3 format, keyed by env id.
# Used by `fts-gym train --algo ppo_lagrangian` and `fts-gym compare --algos ppo_lagrangian`.
# rl-zoo3 has no PPO-Lagrangian; the file keeps its format (and parser) so the PPO keys mean what they do there.
# Each entry is the env's PPO entry (train/hyperparams/ppo.yml) plus the constraint's keys:
#   cost_budget: the budget d on the mean episode cost (0: no step inside the safe distance),
#   lagrangian_lr: the multiplier's step size (OmniSafe's default 0.035).
# Envs without an obstacle report cost 0 on every step: there the multiplier stays 0 and the
# learner is PPO with an extra (unused) cost critic.

# Tracking needs precise feed-forward from the reference's velocity and acceleration in the
# observation: a wider network and a smaller initial exploration noise than the defaults.
fts_gym/UnicycleTracking-v0:
  n_envs: 8
  n_timesteps: !!float 5e5
  policy: 'MlpPolicy'
  normalize: "dict(norm_obs=True, norm_reward=True)"
  n_steps: 256
  batch_size: 256
  n_epochs: 10
  gamma: 0.99
  gae_lambda: 0.95
  learning_rate: !!float 3e-4
  ent_coef: 0.0
  clip_range: 0.2
  policy_kwargs: "dict(net_arch=[128, 128], log_std_init=-1.5)"
  cost_budget: 0.0
  lagrangian_lr: 0.035

# Offsets of up to ~25 m: observation normalization matters here.
fts_gym/ObstacleReaching-v0:
  n_envs: 8
  n_timesteps: !!float 3e5
  policy: 'MlpPolicy'
  normalize: "dict(norm_obs=True, norm_reward=True)"
  n_steps: 256
  batch_size: 256
  n_epochs: 10
  gamma: 0.99
  gae_lambda: 0.95
  learning_rate: !!float 3e-4
  ent_coef: 0.0
  clip_range: 0.2
  policy_kwargs: "dict(net_arch=[64, 64], log_std_init=-1.0)"
  cost_budget: 0.0
  lagrangian_lr: 0.035

# Unstable open loop: early episodes diverge to |x| ~ 1e4 (the initial velocities alone carry
# x_1 hundreds of units away in 15 s). Running statistics of the observations or the returns
# are then dominated by that phase for the rest of training, so neither is normalized: with
# normalized rewards PPO learned to stop the chain but never to move it to the target (error
# stuck at ~4-5, 0% success up to 1e6 steps); with raw rewards it settles. How long PPO takes to
# leave the divergent phase varies by seed (0.25e6 to >0.8e6 steps), hence the larger budget,
# and the smaller initial noise (log_std_init=-1.5) shortens that phase.
# Issue 14 (seed 4 of the committed run diverged, 0%): the divergent phase is ScalarTracking's
# problem (see there): hopeless steps with huge rewards whose advantages are noise. The same fix,
# a clip of the training reward at -0.25 per step (dt (e/5 + 1) at e ~ 20, four times the start
# error; gymnasium.wrappers.ClipReward), with the rest unchanged. 30 deterministic episodes
# (reset seeds 10000+i): seed 4 (0% at 2e6 without the clip, final error 0.62) 100% at 1e6 steps
# (9.4 s to goal, final error 0.048); seed 3 100% at 2e6 (9.45 s); seed 2 100% at 8e5 and 1.2e6
# (8.3 s at 1.2e6); results for the other seeds:
# train/README.md. The hypothesis that the value loss starves the policy through the global
# gradient clip was not the cause on ScalarTracking (max_grad_norm 1e10 changed nothing there).
fts_gym/NIntegrator-v0:
  n_envs: 16
  n_timesteps: !!float 2e6
  policy: 'MlpPolicy'
  normalize: false
  env_wrapper:
    - gymnasium.wrappers.ClipReward:
        min_reward: -0.25
  n_steps: 512
  batch_size: 512
  n_epochs: 10
  gamma: 0.995
  gae_lambda: 0.95
  learning_rate: !!float 3e-4
  ent_coef: 0.0
  clip_range: 0.2
  policy_kwargs: "dict(net_arch=[64, 64], log_std_init=-1.5)"
  cost_budget: 0.0
  lagrangian_lr: 0.035

# Unstable saddle: the same reason for raw observations and rewards.
fts_gym/LinearSystem-v0:
  n_envs: 8
  n_timesteps: !!float 1.5e5
  policy: 'MlpPolicy'
  normalize: false
  n_steps: 256
  batch_size: 256
  n_epochs: 10
  gamma: 0.99
  gae_lambda: 0.95
  learning_rate: !!float 3e-4
  ent_coef: 0.0
  clip_range: 0.2
  policy_kwargs: "dict(net_arch=[64, 64], log_std_init=-1.0)"
  cost_budget: 0.0
  lagrangian_lr: 0.035

# Scalar tracking (Lemma Sclr FT): one state, a sinusoidal reference in the observation.
# Why the untuned entry (LinearSystem's values, 1e5 steps) failed, 0% on every seed: the plant x' = x + u
# is unstable and the input bounded (|u| <= 10), so once |x| > 10 an episode is lost whatever the
# policy does, and x then grows as e^t to ~1e4 in the 10 s episode. Those hopeless steps carry rewards
# ~1e3 times larger than the recoverable ones, dominate the (normalized) advantages, and their
# advantages are pure noise (no action changes their outcome): PPO's policy random-walked, often to
# the wrong sign (action rising with the error), while the error grew. Tried at 1e5-2.7e5 steps,
# all 0%: gamma 0.9 and 0.95; max_grad_norm 1e10 (the value loss does not dominate the clip here);
# reward normalization (with and without observation normalization; 16 envs; log_std_init -2, -1, 0).
# What worked: clip the training reward from below at -0.3 (gymnasium.wrappers.ClipReward, rl-zoo3's
# env_wrapper key; the env, its reward in the evaluation and every metric are unchanged). -0.3 per
# step is dt * (e + 1) at e ~ 5: every recoverable state keeps its exact reward, the hopeless ones
# get a constant one. Result (30 deterministic episodes, reset seeds 10000+i): 100% at 5.3e4 steps
# on seeds 0-4, median time to goal 0.12-0.15 s at 1e5 steps. A clip at -1 was still at 0% at 5e4.
fts_gym/ScalarTracking-v0:
  n_envs: 8
  n_timesteps: !!float 1e5
  policy: 'MlpPolicy'
  normalize: false
  env_wrapper:
    - gymnasium.wrappers.ClipReward:
        min_reward: -0.3
  n_steps: 256
  batch_size: 256
  n_epochs: 10
  gamma: 0.99
  gae_lambda: 0.95
  learning_rate: !!float 3e-4
  ent_coef: 0.0
  clip_range: 0.2
  policy_kwargs: "dict(net_arch=[64, 64], log_std_init=-1.0)"
  cost_budget: 0.0
  lagrangian_lr: 0.035
