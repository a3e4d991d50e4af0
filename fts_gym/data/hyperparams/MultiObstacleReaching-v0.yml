# Hyperparameters of fts_gym/MultiObstacleReaching-v0 per learner: rl-zoo3's keys (fts_gym.training.hyperparams reads them).
# The budget of a learner is its n_timesteps; `fts-gym train` and `fts-gym compare` use these entries.
# Training runs on the env's default "train" layouts; the protocol scores on the held-out "test" layouts.

ppo:
  # Offsets of up to ~25 m and a new layout every episode: observation normalization matters here.
  # Potential-based shaping on the error (0.5 per metre; SAC's below has 0.2): without it the first 2e5 steps taught
  # PPO to move away from the goal and the discs (30 deterministic held-out episodes at 2e5
  # steps: 0% success, final error 18-58 m from starts about 20 m away, no collision): far from
  # the goal a step toward it changed the reward by ~1%, and the collision penalty made every
  # route past a disc look worse than fleeing.
  # With the shaping, 5 seeds (fts-gym train --env MultiObstacleReaching-v0 --seed S): not learned yet.
  # Seeds 0 and 1 ran the full 1e6 steps, seeds 2-4 stopped at 8.2e5-9.2e5. At 1e6 steps seed 1, on 20
  # deterministic held-out episodes (fts-gym evaluate --policy model.zip --algo ppo --episodes 20), had
  # 0% success, final error 0.37-13.8 m (median 1.6 m) and 3 collisions, against 5-32 m at 1e5 steps.
  # The runs are resumable with a larger --timesteps.
    n_envs: 16
    n_timesteps: !!float 1e6
    policy: 'MlpPolicy'
    normalize: "dict(norm_obs=True, norm_reward=True)"
    env_wrapper:
      - fts_gym.wrappers.PotentialShaping:
          gamma: 0.99
          error_weight: 0.5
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
