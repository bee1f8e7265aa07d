# The paper's adversarial loop (§4.3) on random navigation, for comparison: each iteration replaces
# the formula, and best/ is the iteration with the highest DTW score.
iterations: 8
boolean_layers: 1
accumulate_formulas: false
selection: dtw
policy_objective: network
inference:
  epochs: 100
  n_predicates: 20
  boolean: [{width: 1, type: and}]
policy:
  steps: 200
  batch_size: 64
  objective: hinge
  margin: 0.1
