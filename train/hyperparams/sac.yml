# SAC hyperparameters for the fts_gym environments, in rl-zoo3's format (keyed by env id; the same keys as
# rl-zoo3's own sac.yml entries). Used by `fts-gym train --algo sac` / `fts-gym compare --algos sac`, and by
# rl-zoo3 itself:
#   python -m rl_zoo3.train --algo sac --env fts_gym/LinearSystem-v0 --gym-packages fts_gym \
#       --conf-file train/hyperparams/sac.yml
# Budget: SB3's SAC runs about 170 env steps/s on one core with one gradient step per env step; here
# 16 envs share each update (train_freq 1 per env = 16 env steps, gradient_steps 2: 8 env steps per
# gradient step). Under a load of ~10 (other jobs), LinearSystem's entry ran 96k steps in 431 s.
# How SAC was tuned (issue 14; scratch script, 30 deterministic episodes on reset seeds 10000+i; the
# machine was shared with ~6 other jobs, load 8-12, so wall times below are not alone-times):
# - the first plan (lr 1e-3, tau 0.02, gamma 0.99, ent_coef 'auto', 8 envs, gradient_steps 2) reached
#   0% on LinearSystem at 40k steps, and 0% again at 64k with 16 envs and the training-reward clip
#   of ppo.yml: the deterministic policy settled at a fixed point off the goal (final error 0.1-0.9,
#   the same in every episode), with Q(goal) ~ -3 where the true value is ~0.
# - ent_coef 'auto' starts the temperature at 1, ~100x the per-step reward here (|r| ~ 0.05 near the
#   goal): 'auto_0.005' starts it at the reward's scale. With that change only: still 0% at 64k
#   (final error 0.67).
# - target_entropy -3 per action dimension (SB3's default is -1 per dimension: sigma ~ 0.1 of the
#   bound, 1 unit of input, so the training data never stayed inside the 0.05 tolerance): final
#   error 0.06 at 16k, but then drifting off again (0.33 at 32k, 0.82 at 48k): a lazy policy,
#   actions ~0.1 where PPO saturates.
# - gamma 0.95 and tau 0.05 on top (these tasks settle in 0.15-0.3 s; Q-learning propagates values
#   one step per target update, so a 100-step horizon with tau 0.02 is slow to learn): LinearSystem
#   100% from 4.8e4 steps (0.20-0.25 s to goal, final error 0.01-0.03, seed 0). That is the recipe
#   below: 16 envs, train_freq 1, gradient_steps 2 (8 env steps per gradient step), [64, 64].
# - the training-reward clip of ppo.yml (env_wrapper ClipReward) on the unstable plants, for the
#   same reason as there (bounded Q targets; the hopeless divergent steps get a constant reward).
# Only settled entries are live (all five are, since session 7); an untuned one would be commented out (kept as
# the starting point), so `fts-gym compare` without --algos runs SAC on the envs with a live entry only and its
# tables list SAC as left out elsewhere; `--algos sac --envs <env>` on such an env fails with the file's list of entries.
# normalize: observations only where PPO normalizes them (the same reasons as in ppo.yml); SAC's
# rewards are never normalized (its entropy temperature adapts to their scale).

# Issue 14, session 6: settled by potential-based reward shaping (fts_gym.wrappers.PotentialShaping, a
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
fts_gym/UnicycleTracking-v0:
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

# Issue 14, session 6: settled by potential-based shaping (PotentialShaping, see UnicycleTracking above) on the
# error itself, -0.2 e (error_weight 0.2 reward per metre; standing still stays a loss, -0.05 - 0.001 e per
# step, and a collision stays 7 worse than the path around): the critic now starts out knowing that nearer
# the goal is better, where the entry below had Q flat in the action far from the goal and the policy
# stopped behind the obstacle. The same entry otherwise. Seeds 1 and 3 (0% without shaping; 30
# deterministic episodes per 3.2e4-step checkpoint): seed 1 100% from 1.6e5 on (4.1-4.2 s to goal; 0.053
# error and 83% violations at 1.28e5 on the way), seed 3 100% from 6.4e4 on (4.03-4.15 s), no violation
# at any checkpoint after. The penalty potential of UnicycleTracking (w_p = dt / (1 - gamma) = 2.5) was
# worse here (seed 1: 100% at 2.24e5-2.88e5, then 0% at 3.2e5, final error 0.79): its steep part inside
# the tolerance makes step rewards of ~0.7 next to -0.05 elsewhere.
# Before (not settled,
# sac1): without the shaping only seed 0 of 5 learns at 3.2e5 steps (the comparison's
# 100 episodes: seed 0 100%, 4.25 s to goal, violation rate 0; seeds 1-4 0%, final error 13.6, 1.18, 4.47,
# 15.3, no violations). Resumed to 4.8e5: seed 2 100% from 3.84e5; seeds 1, 3, 4 still 0% (error
# 12.1, 3.58, 13.5, shrinking slowly). More in train/README.md ("How SAC ... were tuned").
# Observations normalized (offsets up to ~25 m), as in ppo.yml. What was tried on seed 0 (30 deterministic
# episodes, reset seeds 10000+i):
# - LinearSystem's recipe (gamma 0.98, auto_0.005, target_entropy -6): 0% at 9.6e4, every episode stopped
#   at the same point behind the obstacle (error 13.2 = |tau - o| - d_c).
# - gamma 0.99, auto_0.1, target_entropy -4: the temperature fell to 2e-4 by 6.4e4 steps, the policy
#   stopped at a point (error 15.6, its mean action exactly 0 there), and from 9.6e4 steps it drove
#   into the obstacle instead: with gamma 0.99 a collision (penalty 10, then the episode ends) is worth
#   about as much as standing still (-0.05 (1 + e/10) / (1 - gamma) ~ -12), so the critic saw no
#   difference. gamma 0.98 (standing still ~ -6, the goal path ~ -4) removes that.
# - gamma 0.98 with 8-step returns (n_steps 8), auto_0.1 or a fixed ent_coef 0.01: 0% at 1.6e5, stopped
#   at error 9-16 with one offset component near 0 and the other untouched.
# Diagnosis (critic along an episode): far from the goal the reward is -0.05 (1 + e/10) per step, so one
# step of full speed changes it by ~1%; the critic's action dependence there was 0.01-0.02 (expected
# ~0.06), and where Q is flat the squashed Gaussian's entropy term pulls the mean to 0: the policy
# stops. What helps is exploration that stays (a fixed ent_coef, not 'auto', so sigma stays ~0.3-0.6
# where Q is flat) and a longer budget: ent_coef 0.003 (below: 16 envs, 2 gradient steps per vector step,
# gamma 0.98, tau 0.02, no reward clip):
# error 12.5 (1.6e4), 8.5 (4.8e4-1.1e5), 1.36 (1.6e5), 0.25-0.06 (1.76e5-2.72e5, 100% only at 2.24e5),
# then 100% at 2.88e5, 3.04e5 and 3.2e5 (median time to goal 4.05-4.1 s, the physical limit's median
# is 4.05 s; violation rate 0; final error 0.01-0.02). That run was resumed at 1.6e5; the fresh 3.2e5
# run of the comparison: 0.04-0.09 at 1.6e5-2.56e5, 100% at 2.88e5 and 3.2e5. ent_coef 0.001 was still
# at error 16 at 1.3e5.
fts_gym/ObstacleReaching-v0:
  n_envs: 16
  n_timesteps: !!float 3.2e5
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
  policy_kwargs: "dict(net_arch=[64, 64])"

# Issue 14, session 7: live, and every seed at 100% in the comparison, but only through the comparison's checkpoint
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
# Sessions 5-6 (seed 0, 30 deterministic episodes per checkpoint): LinearSystem's recipe with a longer horizon
# (gamma 0.99, tau 0.02, target_entropy -3, lin_1e-3) and the -0.25 reward clip, 2.5e5 steps: 0% at every
# checkpoint, the policy only stops the chain (final error 8.1-9.6). The reward shaping that settled
# UnicycleTracking and ObstacleReaching (error or penalty potential, capped at e = 20), with 1e5-5e5 buffers, 0.5-1
# gradient steps per env step, [256, 256] nets, target_entropy -6, gamma 0.95-0.995, 4-step returns, up to 1e6
# steps: 0% at every checkpoint of seed 0 (best median final error 0.057). Near the target the deterministic
# action is ~1e-4 of the bound while the critic's argmax is +0.6, min(Q1, Q2) varying by 0.17 over the whole
# action box: one 0.05 s step's action gap is within the critic's error. At PPO's budget of 2e6 steps (this entry)
# the runs reach the tolerance, and the checkpoint selection above is what makes every seed count.
fts_gym/NIntegrator-v0:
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

# Unstable saddle: raw observations (as in ppo.yml), the training-reward clip at -0.3 (e ~ 5).
# Seed 0: 0% at 1.6e4 and 3.2e4 steps (final error 0.26, 0.051), 100% at 4.8e4, 6.4e4, 8e4, 9.6e4
# (median time to goal 0.20-0.28 s; PPO 0.15 s, the tuned expert 0.15 s).
# Issue 14, seed 2 (0% in the committed comparison at 8e4 with a constant learning rate 1e-3): not a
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
fts_gym/LinearSystem-v0:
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

# Unstable plant x' = x + u with |u| <= 10: the same training-reward clip at -0.3 as in ppo.yml (the early,
# lost episodes diverge to |x| ~ 1e5). Issue 14's first attempts (seed 0, 30 deterministic episodes on reset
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
fts_gym/ScalarTracking-v0:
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
