# Hyperparameters of fts_gym/LinearSystemSaturated-v0 per learner: rl-zoo3's keys (fts_gym.training.hyperparams reads them).
# The budget of a learner is its n_timesteps; `fts-gym train` and `fts-gym compare` use these entries.

ppo:
  # LinearSystem-v0's entry with 16 envs, gamma 0.995 (the 0.01 s period: 200 steps is 2 s, the longest minimum
  # times are 1.64 s) and 6e5 steps: not trained yet. ScalarTrackingSaturated's two attempts (see there) did not
  # learn at this period, so expect to tune it.
    n_envs: 16
    n_timesteps: !!float 6e5
    policy: 'MlpPolicy'
    normalize: false
    n_steps: 256
    batch_size: 256
    n_epochs: 10
    gamma: 0.995
    gae_lambda: 0.95
    learning_rate: !!float 3e-4
    ent_coef: 0.0
    clip_range: 0.2
    policy_kwargs: "dict(net_arch=[64, 64], log_std_init=-1.0)"

