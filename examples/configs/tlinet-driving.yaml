# TLINet with two Boolean layers, so a disjunction of conjunctions is representable:
# (… ∧ … ∧ …) ∨ (… ∧ … ∧ …), as in the self-driving formula of the paper.
n_predicates: 16             # each feature and direction twice (4 features)
boolean:
  - {width: 2, type: learned}
  - {width: 1, type: learned}
epochs: 200
