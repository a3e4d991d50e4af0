# Hyperparameters of fts_gym/NIntegrator-v0 per learner: rl-zoo3's keys (fts_gym.training.hyperparams reads them).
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
    n_timesteps: !!float 2e6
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

sac:
  # Live, and every seed at 100% in the comparison, but only through the comparison's checkpoint
  # selection (fts_gym.training.checkpoint_eval.select_checkpoint: the latest checkpoint with the best success on the
  # learning curve's 20 validation episodes, rl-zoo3's best model). The final model fails on seeds 2 and 3: the
  # late checkpoints flip across the 0.05 tolerance. Validation success (%) at 2e5, 4e5, ..., 2e6 steps
  # (comparison.json "eval_curve"): seed 0 0,0,0,0,0,0,0,80,0,100; seed 1 0,0,100,5,0,95,0,100,100,100;
  # seed 2 0,100,0,100,0,0,80,90,0,0 (evaluated: 8e5); seed 3 0,0,100,100,100,100,100,100,100,0 (evaluated: 1.8e6);
  # seed 4 0,0,0,0,100,100,0,100,5,100. So 3 of 5 final models succeed; every seed has a checkpoint that does.
  # SAC's deterministic closed loop ends at one fixed point (the same final error in every episode), and between
  # checkpoints that point wanders (seed 2: final error 0.006 at 8e5, 0.32 at 1.8e6, 0.20 at 2e6, on 30 episodes of
  # reset seeds 10000 + i), although the learning rate decays to 0. Per-seed time to goal of the evaluated checkpoints:
  # train/README.md. How it got here:
  # Earlier attempts (seed 0, 30 deterministic episodes per checkpoint): LinearSystem's recipe with a longer horizon
  # (gamma 0.99, tau 0.02, target_entropy -3, lin_1e-3) and the -0.25 reward clip, 2.5e5 steps: 0% at every
  # checkpoint, the policy only stops the chain (final error 8.1-9.6). The reward shaping that settled
  # UnicycleTracking and ObstacleReaching (error or penalty potential, capped at e = 20), with 1e5-5e5 buffers, 0.5-1
  # gradient steps per env step, [256, 256] nets, target_entropy -6, gamma 0.95-0.995, 4-step returns, up to 1e6
  # steps: 0% at every checkpoint of seed 0 (best median final error 0.057). Near the target the deterministic
  # action is ~1e-4 of the bound while the critic's argmax is +0.6, min(Q1, Q2) varying by 0.17 over the whole
  # action box: one 0.05 s step's action gap is within the critic's error. At PPO's budget of 2e6 steps (this entry)
  # the runs reach the tolerance, and the checkpoint selection above is what makes every seed count.
    n_envs: 16
    n_timesteps: !!float 2e6
    policy: 'MlpPolicy'
    normalize: false
    env_wrapper:
      - gymnasium.wrappers.ClipReward:
          min_reward: -0.25
      - fts_gym.wrappers.PotentialShaping:
          gamma: 0.99
          error_weight: 0.5
          max_error: 20.0
    learning_rate: lin_1e-3
    buffer_size: 100000
    batch_size: 256
    learning_starts: 2000
    train_freq: 1
    gradient_steps: 2
    gamma: 0.99
    tau: 0.02
    ent_coef: 'auto_0.005'
    target_entropy: -3.0
    policy_kwargs: "dict(net_arch=[64, 64], log_std_init=-1.0)"
