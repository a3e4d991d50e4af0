# PPO-PID-Lagrangian hyperparameters (fts_gym.training.pid_lagrangian.PPOPIDLagrangian), rl-zoo3 format, keyed by env id.
# Used by `fts-gym train --algo ppo_pid_lagrangian` and `fts-gym compare --algos ppo_pid_lagrangian`.
# Each entry is the env's PPO-Lagrangian entry (train/hyperparams/ppo_lagrangian.yml) with the multiplier's
# gradient step replaced by a PID controller on the cost error e = (mean episode cost) - cost_budget:
#   pid_ki: the integral gain, the plain multiplier's step size (lagrangian_lr 0.035 there),
#   pid_kp: the proportional gain on the EMA (pid_p_ema_alpha) of e: the multiplier rises while episodes
#           violate and falls back to the integral term once they stop,
#   pid_kd: the derivative gain on the rise of the EMA (pid_d_ema_alpha) of the cost over pid_d_delay updates.
# Only ObstacleReaching has a cost (see ppo_lagrangian.yml).
# ppo_pid_lagrangian is evaluated at its cost-aware checkpoint ("safe" selection,
# fts_gym.training.checkpoint_eval.select_checkpoint): the latest checkpoint with the best validation
# success among those with no violating validation episode (20 episodes, reset seeds 900000000 + i).
#
# Measured on ObstacleReaching, seeds 0-4, 6e5 steps, the comparison's 100 episodes (reset seeds 1000000 + i;
# success %, median time to goal s, % episodes violating, multiplier at the evaluated model).
# Three gain settings, the final model / the checkpoint the "safe" selection picks:
# - kp 3, ki 0.035, kd 1, EMAs 0.9 (PPO-Lagrangian's integral plus P and D terms):
#   final: violations 0, 32, 0, 100, 6% (multiplier 0.56, 13.6, 2.6, 30.9, 6.7); success 100% everywhere.
#   safe: seeds 0 and 2 as final, seed 3 at 4.3e5 (100%, 4.25 s, 0%); seeds 1 and 4 have no successful
#   checkpoint without violations (violating 3-32% at every checkpoint from 2.5e5-3e5 on), so the pick
#   is a checkpoint that never reaches the goal (0% success).
# - the same with the raw proportional error (pid_p_ema_alpha 0), seed 1 only: violations 29% (final),
#   3-38% at every successful checkpoint; not continued.
# - ki 0.2 (this entry; PPO-Lagrangian with lagrangian_lr 0.2 had removed the violations of seeds 1
#   and 4 but did not settle): final: violations 100, 0, 0, 100, 5% (multiplier 80, 17.5, 17.3, 103,
#   23.9), time to goal 4.25, 4.7, 4.25, 4.15, 4.6 s. Seeds 0 and 3 are safe up to 4.3e5 and then
#   switch to a route through the safe distance in every episode while the multiplier runs away.
#   safe (100 validation episodes): success 100% on every seed, 4.2, 4.75, 4.25, 4.25, 4.975 s,
#   violations 0% on every seed, at 4.3e5, 5.5e5, 6e5, 4.3e5, 3.7e5 steps (multiplier 4.1, 18.1,
#   17.3, 13.8, 17.2); seed 4 is safe only at that checkpoint (its later ones violate in 5-14%),
#   13% slower than PPO's 4.40 s. On 20 validation episodes the pick of seed 0 (4.9e5) violates in 2%.
# - ki 0.2 with lagrangian_upper 15, seed 0 only: identical to the entry up to 4.9e5, then the same
#   switch (100% violations at 5.5e5 and 6e5 with the multiplier at the cap): the runaway multiplier
#   follows the switch rather than causing it. Not continued.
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
  pid_kp: 3.0
  pid_ki: 0.2
  pid_kd: 1.0
  pid_d_delay: 10
  pid_p_ema_alpha: 0.9
  pid_d_ema_alpha: 0.9
