# Hyperparameters of fts_gym/ScalarTrackingSaturated-v0 per learner: rl-zoo3's keys (fts_gym.training.hyperparams reads them).
# The budget of a learner is its n_timesteps; `fts-gym train` and `fts-gym compare` use these entries.

ppo:
  # Did not learn in the budgets tried (seed 0; 100 comparison episodes, deterministic actions):
  # - ScalarTracking-v0's entry with gamma 0.995 and the training-reward clip scaled to the 0.01 s period
  #   (-0.06 = dt (e + 1) at e ~ 5), 8 envs, 3e5 steps (this entry): 0% success, every episode ends at the
  #   same offset from the reference (final error 0.236, the tolerance is 0.05).
  # - The same without the clip on the native vector env (16 envs, 6e5 steps): 0%, final error 3.89 in every
  #   episode (the loop leaves the recoverable set).
  # The 0.01 s period makes one action's effect on the reward five times smaller than at 0.05 s; a longer
  # budget or SAC's short-horizon recipe of ScalarTracking-v0 are the next things to try.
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

