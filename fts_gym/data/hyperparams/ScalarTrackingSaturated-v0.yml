# Hyperparameters of fts_gym/ScalarTrackingSaturated-v0 per learner: rl-zoo3's keys (fts_gym.training.hyperparams reads them).
# The budget of a learner is its n_timesteps; `fts-gym train` and `fts-gym compare` use these entries.

ppo:
  # (measured results: below, after training)
    n_envs: 8
    n_timesteps: !!float 3e5
    policy: 'MlpPolicy'
    normalize: false
    env_wrapper:
      - gymnasium.wrappers.ClipReward:
          min_reward: -0.06
    n_steps: 256
    batch_size: 256
    n_epochs: 10
    gamma: 0.995
    gae_lambda: 0.95
    learning_rate: !!float 3e-4
    ent_coef: 0.0
    clip_range: 0.2
    policy_kwargs: "dict(net_arch=[64, 64], log_std_init=-1.0)"

