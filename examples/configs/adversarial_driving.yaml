# The adversarial loop on the self-driving scenario (paper §5.3), with the speed-limit rule conjoined,
# counterexample-guided (docs/training.md).
# `stlgan adversarial demos.npz --env driving -c examples/configs/adversarial_driving.yaml -o runs/drive`
iterations: 4
boolean_layers: 2          # (… ∧ …) ∨ (… ∧ …): one conjunction per situation
accumulate_formulas: true
selection: last
policy_objective: formula
rules:
  - "G[0,57] ((v_eg <= 10) & (v_eg > -1))"
inference:
  epochs: 100
  n_predicates: 16         # 4·n_f branches: recovers the two-situation structure (2·n_f did not)
policy:
  steps: 300
  batch_size: 64
  objective: hinge
  margin: 0.1
