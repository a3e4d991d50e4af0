# Hyperparameters of fts_gym/ObstacleReaching-v0 per learner: rl-zoo3's keys (fts_gym.training.hyperparams reads them).
# The budget of a learner is its n_timesteps; `fts-gym train` and `fts-gym compare` use these entries.

ppo:
  # Offsets of up to ~25 m: observation normalization matters here.
    n_envs: 8
    n_timesteps: !!float 3e5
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

sac:
  # Settled by potential-based shaping (PotentialShaping, see UnicycleTracking above) on the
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

ppo_lagrangian:
  # Offsets of up to ~25 m: observation normalization matters here.
  # The committed 3e5-step runs (success 100, 0, 0, 100, 100%, violations 13, 27, 0, 0, 46%):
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

ppo_pid_lagrangian:
  # PPO-Lagrangian's entry with the multiplier's gradient step replaced by a PID controller on the cost
  # error (fts_gym.training.pid_lagrangian); evaluated at its cost-aware ("safe") checkpoint.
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
  # The committed learner: the five runs of this entry exported at their "safe" checkpoints
  # (fts-gym export --algos ppo_pid_lagrangian, fts_gym/data/policies/ObstacleReaching-v0/). With
  # fts-gym compare --pretrained --env ObstacleReaching-v0 --jobs 2: violations 0% on every seed, success
  # 100%, median time to goal 4.2, 4.75, 4.25, 4.25, 4.975 s (IQM 4.42 s; PPO's seeds 4.25-4.7 s, IQM
  # 4.40 s; PPO-Lagrangian violations 0, 33, 4, 0, 9%). Seed 4 is 13% slower than PPO's IQM and no
  # checkpoint selection changes that: its checkpoints within 10% (4.3e5, 4.9e5, 5.5e5, 6e5 steps; 4.75,
  # 4.65, 4.625, 4.6 s on the comparison's episodes) violate in 4, 13, 3, 3% of the 100 validation
  # episodes (the exported eval_curve) and 6, 14, 5, 5% of the comparison's (fts_gym.evaluation.evaluate
  # of each checkpoint on them); its only successful checkpoint without a violating validation episode
  # is the committed one. Taking the fastest validation time to goal among the checkpoints with full success and no
  # violating validation episode picks the same checkpoint as "safe" on all five seeds; allowing 1% of
  # validation episodes to violate would pick seed 0's 4.9e5 (2% on the comparison's episodes).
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
