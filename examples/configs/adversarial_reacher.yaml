# The adversarial loop on the MuJoCo reacher (paper §5.2), as benchmarks/bench_mujoco.py runs it
# (docs/mujoco.md). With --refit-every 1 the dynamics are refitted on the policy's real rollouts
# after every iteration, as in the benchmark; best/ is chosen in the real simulator.
# `stlgan adversarial reacher.npz --env mujoco-reacher -c examples/configs/adversarial_reacher.yaml --refit-every 1 -o runs/reacher`
iterations: 8
accumulate_formulas: true   # every iteration's formula stays, frozen: the specification only tightens
selection: last
policy_objective: formula   # the policy trains on the decoded formula, one term per conjunct
random_negatives: 300       # iteration 0: random-control rollouts
rollouts_per_iteration: 300 # negatives added by each iteration's policy
inference:
  epochs: 60
policy:
  steps: 300
  batch_size: 128
  objective: expert         # each conjunct as robust as the typical demonstration (docs/training.md)
  expert_quantile: 0.5
  control_weight: 10        # the reward charges ‖u‖²; the expert loss is unit-free, about 10× the mean's
