# Hyperparameters of fts_gym/UnicycleTracking-v0 per learner: rl-zoo3's keys (fts_gym.training.hyperparams reads them).
# The budget of a learner is its n_timesteps; `fts-gym train` and `fts-gym compare` use these entries.

ppo:
  # Tracking needs precise feed-forward from the reference's velocity and acceleration in the
  # observation: a wider network and a smaller initial exploration noise than the defaults.
    n_envs: 8
    n_timesteps: !!float 5e5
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
    policy_kwargs: "dict(net_arch=[128, 128], log_std_init=-1.5)"

sac:
  # Settled by potential-based reward shaping (fts_gym.wrappers.PotentialShaping, a
  # training-only env_wrapper like ClipReward: the env, its reward and every metric are unchanged; Ng et al.
  # 1999: the shaped MDP has the same optimal policies for the learner's gamma). Potential -w_p p(e), with p the
  # reward's error terms per second and w_p = dt / (1 - gamma) = 0.05 / 0.03: the shaped step reward is then
  # w_p (p(e) - p(e')) less the effort term, so the critic learns only what an action does to the error,
  # not the value (~ -1.3) of tracking, which drowned it below (the critic was flat in the action). Seed 0, 30
  # deterministic episodes per 2e4-step checkpoint, the rest of the entry unchanged: 100% at 2e4 but at
  # 9.85 s (inside the tolerance only at the end), 0% at 4e4 (final error 0.059), then 100% at every
  # checkpoint from 6e4 (8.35 s to goal at 6e4, 6.65 s at 1.2e5, 0.60-0.62 s from 1.4e5 on; final error
  # 0.003-0.02). Per-seed results of the committed run: train/README.md.
  # Before (not settled; loaded
  # machine, 375-450 s per 2e5-step run). This entry without the shaping (LinearSystem's recipe with normalized
  # observations as in ppo.yml, gamma 0.97, [128, 128], lr lin_1e-3), 2e5 steps: 0% at 2.5e4 and 5e4,
  # then flickering (100% at 7.5e4, 1.25e5 and 1.5e5, but with time to goal 9.85-9.95 s of the 10 s
  # episode; 0% at 1e5, 1.75e5 and 2e5, final error 0.074 at 2e5). The deterministic closed loop
  # tracks, but loosely: the error wanders between 0.02 and 0.18 along the reference (the policy
  # drives in reverse, u ~ -1.3 m/s), so success is whether the last steps happen to fall inside
  # 0.05. The critic is nearly flat: along that trajectory min(Q1, Q2) over the whole action box
  # [-1, 1]^2 varies by 0.06-0.15 around -1.3 (~ -0.04 / (1 - gamma), the mean per-step reward over
  # the horizon): the action's effect on the value is not resolved.
  # Tried on top: lin_2e-3 with gamma 0.98: training return -6.5 at 2e5 (-7.8 above), deterministic
  # 0% at every checkpoint but 1e5 (final error 0.024 there, 0.07-0.11 from 1.25e5 on); batch 1024
  # with [256, 256] nets ran more than 2x slower per update and was stopped after 3 min. PPO takes
  # 5e5 steps x 10 epochs here; 2.5e4 gradient steps (2e5 env steps, 16 envs, 2 gradient steps per
  # vector step) were what the CPU allowed per seed, and the training return was still improving at
  # the end. More gradient steps do help: 8 envs with gradient_steps 4 (5e4 gradient steps in 1e5 env
  # steps, 793 s loaded): training return -5.8 at 8.2e4 (-7.8 above), the deterministic error band
  # along the reference 0.006-0.09 (0.02-0.18 above), yet still across the tolerance: 100% at 5e4
  # and 6.25e4 (time to goal 9.9-10 s), 0% at 7.5e4-1e5 (final error 0.050-0.057). Next, with more
  # CPU: more gradient steps again (SB3's default of one per env step) and a wider critic.
    n_envs: 16
    n_timesteps: !!float 2e5
    policy: 'MlpPolicy'
    normalize: "dict(norm_obs=True, norm_reward=False)"
    env_wrapper:
      - fts_gym.wrappers.PotentialShaping:
          gamma: 0.97
          penalty_weight: 1.6667
    learning_rate: lin_1e-3
    buffer_size: 300000
    batch_size: 256
    learning_starts: 2000
    train_freq: 1
    gradient_steps: 2
    gamma: 0.97
    tau: 0.05
    ent_coef: 'auto_0.005'
    target_entropy: -6.0
    policy_kwargs: "dict(net_arch=[128, 128], log_std_init=-1.0)"
