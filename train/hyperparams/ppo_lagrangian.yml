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
fts_gym/NIntegrator-v0:
  n_envs: 16
  n_timesteps: !!float 2e6
  policy: 'MlpPolicy'
  normalize: false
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
# Not tuned: the LinearSystem entry's values with a smaller budget; raw observations (all O(1)).
fts_gym/ScalarTracking-v0:
  n_envs: 8
  n_timesteps: !!float 1e5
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
