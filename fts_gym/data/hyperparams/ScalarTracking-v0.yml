# Hyperparameters of fts_gym/ScalarTracking-v0 per learner: rl-zoo3's keys (fts_gym.training.hyperparams reads them).
# The budget of a learner is its n_timesteps; `fts-gym train` and `fts-gym compare` use these entries.

ppo:
  # Scalar tracking (Lemma Sclr FT): one state, a sinusoidal reference in the observation.
  # Why the untuned entry (LinearSystem's values, 1e5 steps) failed, 0% on every seed: the plant x' = x + u
  # is unstable and the input bounded (|u| <= 10), so once |x| > 10 an episode is lost whatever the
  # policy does, and x then grows as e^t to ~1e4 in the 10 s episode. Those hopeless steps carry rewards
  # ~1e3 times larger than the recoverable ones, dominate the (normalized) advantages, and their
  # advantages are pure noise (no action changes their outcome): PPO's policy random-walked, often to
  # the wrong sign (action rising with the error), while the error grew. Tried at 1e5-2.7e5 steps,
  # all 0%: gamma 0.9 and 0.95; max_grad_norm 1e10 (the value loss does not dominate the clip here);
  # reward normalization (with and without observation normalization; 16 envs; log_std_init -2, -1, 0).
  # What worked: clip the training reward from below at -0.3 (gymnasium.wrappers.ClipReward, rl-zoo3's
  # env_wrapper key; the env, its reward in the evaluation and every metric are unchanged). -0.3 per
  # step is dt * (e + 1) at e ~ 5: every recoverable state keeps its exact reward, the hopeless ones
  # get a constant one. Result (30 deterministic episodes, reset seeds 10000+i): 100% at 5.3e4 steps
  # on seeds 0-4, median time to goal 0.12-0.15 s at 1e5 steps. A clip at -1 was still at 0% at 5e4.
    n_envs: 8
    n_timesteps: !!float 1e5
    policy: 'MlpPolicy'
    normalize: false
    env_wrapper:
      - gymnasium.wrappers.ClipReward:
          min_reward: -0.3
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
  # Unstable plant x' = x + u with |u| <= 10: the same training-reward clip at -0.3 as in ppo.yml (the early,
  # lost episodes diverge to |x| ~ 1e5). The first attempts (seed 0, 30 deterministic episodes on reset
  # seeds 10000+i), all with LinearSystem's recipe otherwise:
  # - auto_0.005 with target_entropy -3: final error 0.35 at 6.4e4 steps; the temperature climbed to 0.59 (in
  #   the lost, clipped states the squashed policy saturates, its entropy falls below the target).
  # - fixed ent_coef 0.002, gamma 0.95: final error 0.084 at 1.5e5 steps (the same in every episode: a limit
  #   cycle off the reference). With buffer_size 20000 (the divergent early data leave the buffer once the
  #   policy holds the state): "100%" from 7.7e4 steps but only by being inside the tolerance at t = 10 s
  #   (median time to goal 9.2-9.65 s): the error wandered +-0.1 around the reference.
  # - gamma 0.8, ent_coef 0.0005: the divergent phase ended at 2.9e4 steps instead of 4.8e4, tracking still
  #   +-0.1 (time to goal 8.9-10 s). Diagnosis (critic and actor of these runs along an episode): Q(s, .) was
  #   nearly flat in the action (0.01-0.02 between the best and the policy's action where the true difference
  #   is ~0.05-0.1) and the actor lacked the feedback on the error (a = -0.12 where the one-step deadbeat
  #   input is +0.05). The reward is a function of the next error only and the input can move the error
  #   by up to 0.5 per step, so the greedy (one-step) policy is already the time-optimal one here: a short
  #   horizon loses nothing, and it shrinks the state-value part of Q (~r / (1 - gamma)) against the
  #   action-dependent part.
  # - gamma 0.5, ent_coef 0.0002 (this entry): 100% from 9.6e3 steps (no divergent phase), tracking from
  #   5.8e4 steps (median time to goal 0.23-0.33 s at 5.8e4-9.6e4, final error 0.01-0.036).
    n_envs: 16
    n_timesteps: !!float 9.6e4
    policy: 'MlpPolicy'
    normalize: false
    env_wrapper:
      - gymnasium.wrappers.ClipReward:
          min_reward: -0.3
    learning_rate: !!float 1e-3
    buffer_size: 20000
    batch_size: 256
    learning_starts: 2000
    train_freq: 1
    gradient_steps: 2
    gamma: 0.5
    tau: 0.05
    ent_coef: 0.0002
    policy_kwargs: "dict(net_arch=[64, 64])"
