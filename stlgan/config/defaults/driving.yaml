# The driving system's defaults (the self-driving scenario of paper §5.3): the base layer of every
# command's config on this system (system defaults < -c FILE < --set < explicit flags;
# docs/training.md, "Per-system defaults").
adversarial:
  iterations: 4
  boolean_layers: 2          # (… ∧ …) ∨ (… ∧ …): one conjunction per situation (pedestrian, none);
                             # with one layer the policy never stopped for a pedestrian (0 % in 8 iterations)
  accumulate_formulas: true
  selection: last
  policy_objective: formula
  rules:                     # the road's speed limit, conjoined to TLINet and frozen (a requirement)
    - "G[0,57] ((v_eg <= 10) & (v_eg > -1))"
  inference:
    epochs: 100
    n_predicates: 16         # 4·n_f branches: recovers the two-situation structure (2·n_f did not)
  policy:
    steps: 300
    batch_size: 64
    objective: hinge
    margin: 0.1
finetune:
  anchor_weight: 0.1         # keep the loop's behaviour where the new objective is silent: without it the
                             # policies fine-tuned to the limit 4 braked below 1 m/s in the last steps of
                             # 6–12 % of the episodes without a pedestrian (docs/training.md, "The anchor")
