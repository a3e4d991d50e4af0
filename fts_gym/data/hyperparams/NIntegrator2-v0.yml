# Hyperparameters of fts_gym/NIntegrator2-v0 per learner: rl-zoo3's keys (fts_gym.training.hyperparams reads them).
# The budget of a learner is its n_timesteps; `fts-gym train` and `fts-gym compare` use these entries.

ppo:
  # Unstable open loop: early episodes diverge to |x| ~ 1e4 (the initial velocities alone carry
  # x_1 hundreds of units away in 15 s). Running statistics of the observations or the returns
  # are then dominated by that phase for the rest of training, so neither is normalized: with
  # normalized rewards PPO learned to stop the chain but never to move it to the target (error
  # stuck at ~4-5, 0% success up to 1e6 steps); with raw rewards it settles. How long PPO takes to
  # leave the divergent phase varies by seed (0.25e6 to >0.8e6 steps), hence the larger budget,
  # and the smaller initial noise (log_std_init=-1.5) shortens that phase.
  # Seed 4 of the committed run diverged (0%): the divergent phase is ScalarTracking's
  # problem (see there): hopeless steps with huge rewards whose advantages are noise. The same fix,
  # a clip of the training reward at -0.25 per step (dt (e/5 + 1) at e ~ 20, four times the start
  # error; gymnasium.wrappers.ClipReward), with the rest unchanged. 30 deterministic episodes
  # (reset seeds 10000+i): seed 4 (0% at 2e6 without the clip, final error 0.62) 100% at 1e6 steps
  # (9.4 s to goal, final error 0.048); seed 3 100% at 2e6 (9.45 s); seed 2 100% at 8e5 and 1.2e6
  # (8.3 s at 1.2e6); results for the other seeds:
  # train/README.md. The hypothesis that the value loss starves the policy through the global
  # gradient clip was not the cause on ScalarTracking (max_grad_norm 1e10 changed nothing there).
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

