# SAC hyperparameters for the fts_gym environments, in rl-zoo3's format (keyed by env id; the same keys as
# rl-zoo3's own sac.yml entries). Used by `fts-gym train --algo sac` / `fts-gym compare --algos sac`, and by
# rl-zoo3 itself:
#   python -m rl_zoo3.train --algo sac --env fts_gym/LinearSystem-v0 --gym-packages fts_gym \
#       --conf-file train/hyperparams/sac.yml
# Budget: SB3's SAC runs about 170 env steps/s on one core of the 2-core machine with one gradient step
# per env step. Here 8 envs share each update (train_freq 1 per env = 8 env steps, gradient_steps 2:
# 4 env steps per gradient step). Measured on LinearSystem with this entry (2 cores shared with other
# jobs, load ~6): 362 env steps/s (40k steps in 110 s); with net_arch [256, 256], lr 3e-4, tau 0.005:
# 228 steps/s. At ~360 steps/s one seed of all five envs (6e5 steps) takes ~28 min, so the full
# comparison (5 seeds) costs ~2.3 h of one core, ~1.2 h with --jobs 2.
# NOT TUNED YET: at 40k steps SAC improved LinearSystem's training return from -72 (random) to -9 but
# reached 0% success (deterministic evaluation, 50 episodes); these budgets are a first plan, not a
# result (issue 14 item 2 asks for SAC at >= 90% on every seed).
# normalize: observations only where PPO normalizes them (the same reasons as in ppo.yml); SAC's
# rewards are never normalized (its entropy temperature adapts to their scale).

fts_gym/UnicycleTracking-v0:
  n_envs: 8
  n_timesteps: !!float 1.5e5
  policy: 'MlpPolicy'
  normalize: "dict(norm_obs=True, norm_reward=False)"
  learning_rate: !!float 1e-3
  buffer_size: 200000
  batch_size: 256
  learning_starts: 1000
  train_freq: 1
  gradient_steps: 2
  gamma: 0.99
  tau: 0.02
  ent_coef: 'auto'
  policy_kwargs: "dict(net_arch=[128, 128], log_std_init=-1.0)"

fts_gym/ObstacleReaching-v0:
  n_envs: 8
  n_timesteps: !!float 1e5
  policy: 'MlpPolicy'
  normalize: "dict(norm_obs=True, norm_reward=False)"
  learning_rate: !!float 1e-3
  buffer_size: 200000
  batch_size: 256
  learning_starts: 1000
  train_freq: 1
  gradient_steps: 2
  gamma: 0.99
  tau: 0.02
  ent_coef: 'auto'
  policy_kwargs: "dict(net_arch=[64, 64], log_std_init=-1.0)"

fts_gym/NIntegrator-v0:
  n_envs: 8
  n_timesteps: !!float 1.5e5
  policy: 'MlpPolicy'
  normalize: false
  learning_rate: !!float 1e-3
  buffer_size: 200000
  batch_size: 256
  learning_starts: 1000
  train_freq: 1
  gradient_steps: 2
  gamma: 0.99
  tau: 0.02
  ent_coef: 'auto'
  policy_kwargs: "dict(net_arch=[64, 64], log_std_init=-1.0)"

fts_gym/LinearSystem-v0:
  n_envs: 8
  n_timesteps: !!float 1e5
  policy: 'MlpPolicy'
  normalize: false
  learning_rate: !!float 1e-3
  buffer_size: 200000
  batch_size: 256
  learning_starts: 1000
  train_freq: 1
  gradient_steps: 2
  gamma: 0.99
  tau: 0.02
  ent_coef: 'auto'
  policy_kwargs: "dict(net_arch=[64, 64], log_std_init=-1.0)"

fts_gym/ScalarTracking-v0:
  n_envs: 8
  n_timesteps: !!float 1e5
  policy: 'MlpPolicy'
  normalize: false
  learning_rate: !!float 1e-3
  buffer_size: 200000
  batch_size: 256
  learning_starts: 1000
  train_freq: 1
  gradient_steps: 2
  gamma: 0.99
  tau: 0.02
  ent_coef: 'auto'
  policy_kwargs: "dict(net_arch=[64, 64], log_std_init=-1.0)"
