# The MuJoCo InvertedPendulum's defaults (paper §5.2, learned dynamics): the base layer of every
# command's config on this system (system defaults < -c FILE < --set < explicit flags; docs/training.md,
# "Per-system defaults"). The pendulum needs the paper's loop: each iteration's TLINet explains the
# newest rollouts apart from the demonstrations and the policy climbs that network (the
# counterexample-guided loop scored 24.9 against 50.0 here; docs/benchmarks.md, "Pendulum").
adversarial:
  iterations: 4                 # 2 rounds of 2, the dynamics refitted in between
  accumulate_formulas: false    # the paper's loop: one formula per iteration, none kept
  selection: dtw
  policy_objective: network     # the policy climbs TLINet's smooth robustness (the paper)
  random_negatives: 300         # iteration 0: random-control rollouts through the learned model
  rollouts_per_iteration: 300   # negatives added by each iteration's policy
  inference:
    epochs: 60
  policy:
    steps: 80
learned-dynamics:
  refit_every: 2                # refit on 100 real rollouts of the policy after 2 iterations
