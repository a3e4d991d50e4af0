# Hyperparameters of fts_gym/LinearSystem-v0 per learner: rl-zoo3's keys (fts_gym.training.hyperparams reads them).
# The budget of a learner is its n_timesteps; `fts-gym train` and `fts-gym compare` use these entries.

ppo:
  # Unstable saddle: the same reason for raw observations and rewards.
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

sac:
  # Unstable saddle: raw observations (as in ppo.yml), the training-reward clip at -0.3 (e ~ 5).
  # Seed 0: 0% at 1.6e4 and 3.2e4 steps (final error 0.26, 0.051), 100% at 4.8e4, 6.4e4, 8e4, 9.6e4
  # (median time to goal 0.20-0.28 s; PPO 0.15 s, the tuned expert 0.15 s).
  # Seed 2 (0% in the committed comparison at 8e4 with a constant learning rate 1e-3): not a
  # seed that never learns but a policy that does not stay put. Every checkpoint of the five committed
  # runs (30 deterministic episodes): seed 2 100% at 1.6e4 and 3.2e4-7.2e4, 0% at 8e4; seed 3 0% at
  # 3.2e4 and 5.6e4-7.2e4 and 100% at 8e4; seeds 1 and 4 also drop to 0% at one checkpoint each. The
  # deterministic closed loop always ends at one fixed point (the same final error in every episode),
  # and that point wanders by 0.005-0.16 from one checkpoint to the next around the 0.05 tolerance:
  # at 8e4, seed 2 holds x = (-0.014, 0.061) with actions ~0.01 and the critic at Q ~ -0.45 (both
  # critics), i.e. the critic's action gradient near the goal is below its noise, so the last
  # gradient steps decide on which side of 0.05 the run ends. Fix: rl-zoo3's linear decay of the
  # learning rate to 0 (lin_1e-3), the rest unchanged, so the late updates stop moving the fixed point.
  # Seeds 2 and 3 (30 episodes): 100% from 4e4 steps on at every later checkpoint (final error
  # 0.004-0.02 from 4.8e4 on, 0.0041 and 0.0096 at 8e4; 0.25 s to goal); 8e4 steps keeps a 2x margin.
    n_envs: 16
    n_timesteps: !!float 8e4
    policy: 'MlpPolicy'
    normalize: false
    env_wrapper:
      - gymnasium.wrappers.ClipReward:
          min_reward: -0.3
    learning_rate: lin_1e-3
    buffer_size: 200000
    batch_size: 256
    learning_starts: 2000
    train_freq: 1
    gradient_steps: 2
    gamma: 0.95
    tau: 0.05
    ent_coef: 'auto_0.005'
    target_entropy: -6.0
    policy_kwargs: "dict(net_arch=[64, 64], log_std_init=-1.0)"
