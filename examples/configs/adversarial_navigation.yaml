# The adversarial loop on random navigation (paper §5.1), counterexample-guided (docs/training.md).
# `stlgan adversarial demos.npz --env navigation -c examples/configs/adversarial_navigation.yaml -o runs/nav`
iterations: 10
boolean_layers: 1
accumulate_formulas: true   # every iteration's formula stays, frozen: the specification only tightens
conjunct_coverage: 0.98     # loosen each learned conjunct to accept ≥ 98 % of the demonstrations
selection: last             # best/ = the last iteration (the tightest specification)
policy_objective: formula   # the policy maximises the decoded formula, one hinge term per conjunct
inference:            # TLINet config keys (see docs/inference.md) over the default structure
  epochs: 100
  n_predicates: 20    # 4·n_f predicate → temporal branches (the paper's 2·n_f found fewer conjuncts)
  boolean: [{width: 1, type: and}]
policy:               # LSTM 3 × 64 (paper appendix), hinge objective
  steps: 300
  batch_size: 64
  objective: hinge
  margin: 0.1
