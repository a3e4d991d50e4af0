# Hyperparameters of fts_gym/NIntegrator2-v0 per learner: rl-zoo3's keys (fts_gym.training.hyperparams reads them).
# The budget of a learner is its n_timesteps; `fts-gym train` and `fts-gym compare` use these entries.

ppo:
  # NIntegrator-v0's entry (raw observations and rewards, the training-reward clip at -0.25, log_std_init -1.5;
  # the reasons are in that file) with a quarter of its budget, 5e5 steps (`fts-gym train --env NIntegrator2-v0
  # --seed S`, exported with `fts-gym export --env NIntegrator2-v0 --algos ppo`). `fts-gym compare --pretrained
  # --env NIntegrator2-v0 --jobs 2` (100 paired episodes, reset seeds 1000000 + i, final models): seeds 0, 1, 2,
  # 4 100% success, median time to goal 7.05, 6.10, 5.20, 9.45 s (ratio to the exact lower bound 2.48, 2.14,
  # 1.82, 3.32; the oracle 2.85 s, the tuned expert 3.23 s, the paper's 4.30 s, the LQR 5.45 s). Seed 3 did not
  # learn: 0% at all nine validation checkpoints (57344 to 507904 steps) and on the 100 episodes (final error
  # 10.2), the divergent phase NIntegrator-v0's notes describe, which lasts 0.25e6 to over 0.8e6 steps there.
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

