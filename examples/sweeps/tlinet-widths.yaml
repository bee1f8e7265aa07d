# Tuning the loop: two TLINet widths × two coverages on navigation, 6 seeds each.
#   stlgan sweep examples/sweeps/tlinet-widths.yaml -o sweeps/widths --cpus 2
#   stlgan sweep summarise sweeps/widths
command: adversarial
data: data/navigation-500.npz
env: navigation
config: ../configs/adversarial_navigation.yaml
seeds: 6
grid:
  inference.n_predicates: [10, 20]
  conjunct_coverage: [null, 0.98]
