# Hyperparameters of fts_gym/MultiObstacleReaching-v0 per learner: rl-zoo3's keys (fts_gym.training.hyperparams reads them).
# The budget of a learner is its n_timesteps; `fts-gym train` and `fts-gym compare` use these entries.
# Training runs on the env's default "train" layouts; the protocol scores on the held-out "test" layouts.

ppo:
  # Offsets of up to ~25 m and a new layout every episode: observation normalization matters here.
    n_envs: 16
    n_timesteps: !!float 1e6
    policy: 'MlpPolicy'
    normalize: "dict(norm_obs=True, norm_reward=True)"
    n_steps: 256
    batch_size: 512
    n_epochs: 10
    gamma: 0.99
    gae_lambda: 0.95
    learning_rate: !!float 3e-4
    ent_coef: 0.0
    clip_range: 0.2
    policy_kwargs: "dict(net_arch=[128, 128], log_std_init=-1.0)"

sac:
  # ObstacleReaching's SAC entry (potential-based shaping on the error, a fixed entropy coefficient,
  # gamma 0.98: see that file for why), with 16 envs and wider networks for the 20-D observation,
  # and half its budget.
    n_envs: 16
    n_timesteps: !!float 1.6e5
    policy: 'MlpPolicy'
    normalize: "dict(norm_obs=True, norm_reward=False)"
    env_wrapper:
      - fts_gym.wrappers.PotentialShaping:
          gamma: 0.98
          error_weight: 0.2
    learning_rate: !!float 1e-3
    buffer_size: 200000
    batch_size: 256
    learning_starts: 2000
    train_freq: 1
    gradient_steps: 2
    gamma: 0.98
    tau: 0.02
    ent_coef: 0.003
    policy_kwargs: "dict(net_arch=[128, 128])"
