# Hyperparameters of fts_gym/NIntegrator2-v0 per learner: rl-zoo3's keys (fts_gym.training.hyperparams reads them).
# The budget of a learner is its n_timesteps; `fts-gym train` and `fts-gym compare` use these entries.

ppo:
  # NIntegrator-v0's entry (raw observations and rewards, the training-reward clip at -0.25, log_std_init -1.5;
  # the reasons are in that file) with a quarter of its budget, 5e5 steps. Measured on the comparison's 100
  # episodes (reset seeds 1000000 + i, deterministic actions): seed 0 100% at 507904 steps (median time to goal
  # 7.05 s, final error 0.0041; the exact LP bracket's lower bounds are 2.25-3.45 s, the paper's expert 4.30 s,
  # the tuned expert 3.23 s). Command: fts-gym train --env NIntegrator2-v0 --seed 0; the other seeds: the
  # CHANGELOG.
    n_envs: 16
    n_timesteps: !!float 5e5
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

