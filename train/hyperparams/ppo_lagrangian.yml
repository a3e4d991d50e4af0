# PPO-Lagrangian hyperparameters (fts_gym.training.lagrangian.PPOLagrangian), rl-zoo3 format, keyed by env id.
# Used by `fts-gym train --algo ppo_lagrangian` and `fts-gym compare --algos ppo_lagrangian`.
# rl-zoo3 has no PPO-Lagrangian; the file keeps its format (and parser) so the PPO keys mean what they do there.
# Each entry is the env's PPO entry (train/hyperparams/ppo.yml) plus the constraint's keys:
#   cost_budget: the budget d on the mean episode cost (0: no step inside the safe distance),
#   lagrangian_lr: the multiplier's step size (OmniSafe's default 0.035).
# Only ObstacleReaching has a cost: on the other envs every step costs 0, the multiplier stays 0 and
# the learner would be PPO with an unused cost critic, so they have no entry here and `fts-gym compare`
# runs PPO-Lagrangian on ObstacleReaching only (`--algos ppo_lagrangian --envs <other>` says so).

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

