# PPO-Lagrangian hyperparameters (fts_gym.training.lagrangian.PPOLagrangian), rl-zoo3 format, keyed by env id.
# Used by `fts-gym train --algo ppo_lagrangian` and `fts-gym compare --algos ppo_lagrangian`.
# rl-zoo3 has no PPO-Lagrangian; the file keeps its format (and parser) so the PPO keys mean what they do there.
# Each entry is the env's PPO entry (train/hyperparams/ppo.yml) plus the constraint's keys:
#   cost_budget: the budget d on the mean episode cost (0: no step inside the safe distance),
#   lagrangian_lr: the multiplier's step size (OmniSafe's default 0.035).
# Only ObstacleReaching has a cost: on the other envs every step costs 0, the multiplier stays 0 and
# the learner would be PPO with an unused cost critic, so they have no entry here and `fts-gym compare`
# runs PPO-Lagrangian on ObstacleReaching only (`--algos ppo_lagrangian --envs <other>` says so).

# Offsets of up to ~25 m: observation normalization matters here.
# Issue 14 (the committed 3e5-step runs: success 100, 0, 0, 100, 100%, violations 13, 27, 0, 0, 46%):
# the only change is the budget, 3e5 -> 6e5 steps. Why (diagnosis on the failing seeds, 30
# deterministic episodes on reset seeds 10000+i, 3e5 steps unless said):
# - seeds 1 and 2 did not fail on the constraint but on precision: their checkpoints' final error
#   was still falling at 3e5 (seed 2: 0.34, 0.17, 0.14, 0.14, 0.074 from 1.8e5 to 3e5; seed 1:
#   0.38, 0.080, 0.10, 0.075, 0.061), parked one tolerance away. PPO-Lagrangian learns the
#   precision later than PPO (PPO's seeds 1, 2 crossed 0.05 at 1.8e5-2.2e5) and its exploration
#   noise shrinks more slowly (final log_std -1.4 to -1.75 on the failing seeds, -2 for PPO).
#   A rerun of seed 1 to 6e5 steps (lagrangian_lr 0.035) settled on every checkpoint from 3e5 on
#   (final error 0.006-0.016), with violations 13-47%.
# - Not the cost critic's noise at this multiplier speed: in the cost-free rollouts of the seed-1
#   rerun std(lambda A_c)/(1 + lambda) was 0.002-0.015 against the reward term's 1/(1 + lambda) ~ 0.35.
# - The multiplier (budget 0, plain gradient steps) rises in the first ~20 rollouts, when
#   episodes cost 5-15 steps, to 1.2-2.7, then creeps up to 2-5 (7 at 6e5) on the residual
#   violations of the stochastic policy; it never falls (a budget of 0 cannot be undershot).
# - A faster multiplier (lagrangian_lr 0.2) removed the violations (0% on seeds 1 and 4) but the
#   multiplier jumped to 7-15 in the first 15 rollouts, the exploration noise stopped shrinking
#   (log_std stays near -1.1, -0.8 with the cost-to-go advantage) and the final error stayed at
#   0.05-0.23 (0% success on seed 4; seed 1 oscillating around the tolerance) with each of:
#   a linear learning-rate decay, the cost GAE with lambda_c = 1 (cost_gae_lambda), and two
#   variants tried in code and then removed: the combined advantage rescaled to unit scale per
#   rollout, and the uncentred discounted cost-to-go (no critic) as A_c. With the cost-to-go and
#   log_std_init -2 it collapsed (multiplier 68, final error 9 m).
# - cost_gae_lambda 1 at lagrangian_lr 0.035: seeds 2 and 4 settled (violations 0% and 57%),
#   seed 1 oscillated (0.155, 0.038, 0.086 at the last three checkpoints; violations 20-30%);
#   Adam on the multiplier (lagrangian_optimizer adam, OmniSafe's default; lr 0.1, with
#   cost_gae_lambda 1) on seed 4: settled, violations 67%. Neither is used: no better than this.
# So this learner trades safety for precision at any multiplier speed tried; its violation
# rates are reported as measured, beside PPO + filter's 0. This entry, 5 seeds, the comparison's
# 100 episodes: success 100% on every seed, time to goal 4.1, 4.5, 4.2, 4.2, 4.6 s, violations
# 0, 33, 4, 0, 9% of episodes, final multiplier 1.2, 7.1, 3.6, 5.6, 8.3 (train/README.md).
fts_gym/ObstacleReaching-v0:
  n_envs: 8
  n_timesteps: !!float 6e5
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
  policy_kwargs: "dict(net_arch=[64, 64], log_std_init=-1.0)"
  cost_budget: 0.0
  lagrangian_lr: 0.035
