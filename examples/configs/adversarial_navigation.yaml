# The adversarial loop on random navigation (paper §5.1). `stlgan adversarial demos.npz --env navigation
# -c examples/configs/adversarial_navigation.yaml -o runs/nav`
iterations: 8
boolean_layers: 1
inference:            # TLINet config keys (see docs/inference.md) over the default structure
  epochs: 100
  n_predicates: 20    # 4·n_f predicate → temporal branches (the paper's 2·n_f found fewer conjuncts)
  boolean: [{width: 1, type: and}]
policy:               # LSTM 3 × 64 (paper appendix), hinge objective
  steps: 200
  batch_size: 64
  objective: hinge
  margin: 0.1
