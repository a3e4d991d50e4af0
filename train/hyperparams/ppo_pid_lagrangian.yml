# PPO-PID-Lagrangian hyperparameters (fts_gym.training.pid_lagrangian.PPOPIDLagrangian), rl-zoo3 format, keyed by env id.
# Used by `fts-gym train --algo ppo_pid_lagrangian` and `fts-gym compare --algos ppo_pid_lagrangian`.
# Each entry is the env's PPO-Lagrangian entry (train/hyperparams/ppo_lagrangian.yml) with the multiplier's
# gradient step replaced by a PID controller on the cost error e = (mean episode cost) - cost_budget:
#   pid_ki: the integral gain, the plain multiplier's step size (lagrangian_lr 0.035 there),
#   pid_kp: the proportional gain on the EMA (pid_p_ema_alpha) of e: the multiplier rises while episodes
#           violate and falls back to the integral term once they stop,
#   pid_kd: the derivative gain on the rise of the EMA (pid_d_ema_alpha) of the cost over pid_d_delay updates.
# Only ObstacleReaching has a cost (see ppo_lagrangian.yml).
fts_gym/ObstacleReaching-v0:
  n_envs: 8
  n_timesteps: !!float 6e5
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
  pid_kp: 3.0
  pid_ki: 0.035
  pid_kd: 1.0
  pid_d_delay: 10
  pid_p_ema_alpha: 0.9
  pid_d_ema_alpha: 0.9
