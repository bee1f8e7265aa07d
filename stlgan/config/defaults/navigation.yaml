# The navigation system's defaults (random navigation with a unicycle, paper §5.1): the base layer
# of every command's config on this system (system defaults < -c FILE < --set < explicit flags;
# docs/training.md, "Per-system defaults").
adversarial:
  iterations: 10
  boolean_layers: 1
  accumulate_formulas: true   # the kept conjuncts stay, frozen: the specification only tightens
  conjunct_coverage: 0.995    # loosen each learned conjunct to accept ≥ 99.5 % of the demonstrations
  max_conjuncts: null         # no size budget: the budget 8 cut the demo's policy to 59–74 % (docs/benchmarks.md)
  selection: last             # best/ = the last iteration (the tightest specification)
  policy_objective: formula   # the policy maximises the decoded formula, one hinge term per conjunct
  inference:
    epochs: 100
    n_predicates: 20          # 4·n_f predicate → temporal branches
    boolean: [{width: 1, type: and}]
  policy:
    steps: 300
    batch_size: 64
    objective: hinge
    margin: 0.1
