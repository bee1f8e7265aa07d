# The MuJoCo Reacher's defaults (paper §5.2, learned dynamics): the base layer of every command's
# config on this system (system defaults < -c FILE < --set < explicit flags; docs/training.md,
# "Per-system defaults"). At the plain defaults the reacher scored −16.2 ± 5.0 (the policy satisfied
# its 21-conjunct formula in 10 % of its episodes); with these, −4.32 against −5.20 for GAIL and
# −4.23 for the expert (docs/benchmarks.md, "Reacher").
adversarial:
  iterations: 8
  accumulate_formulas: true     # every iteration's formula stays, frozen: the specification only tightens
  selection: last
  policy_objective: formula     # the policy trains on the decoded formula, one term per conjunct
  random_negatives: 300         # iteration 0: random-control rollouts
  rollouts_per_iteration: 300   # negatives added by each iteration's policy
  inference:
    epochs: 60
  policy:
    steps: 300
    batch_size: 128
    objective: expert           # each conjunct as robust as the typical demonstration (docs/training.md)
    expert_quantile: 0.5
    control_weight: 10          # the reward charges ‖u‖²; the expert loss is unit-free, about 10× the mean's
learned-dynamics:
  refit_every: 1                # refit on the policy's real rollouts after every iteration
