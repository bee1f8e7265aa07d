# Navigation, paper Table 1: the adversarial loop over 6 seeds, then each policy evaluated in
# distribution and fine-tuned into navigation-ood (no expert data) and evaluated there.
#   stlgan generate navigation -n 500 --seed 0 -o examples/sweeps/data/navigation-500.npz
#   stlgan sweep examples/sweeps/navigation.yaml -o sweeps/navigation
#   stlgan sweep summarise sweeps/navigation
command: adversarial
data: data/navigation-500.npz
env: navigation
config: ../configs/adversarial_navigation.yaml
seeds: 6
after:
  eval: [evaluate, "{run}", --env, navigation, -n, "1000", --seed, "10000", --json]
  ood: [finetune, "{run}", --env, navigation-ood, -o, "{run}/ood", --json]
  ood_eval: [evaluate, "{run}/ood", --env, navigation-ood, -n, "1000", --seed, "10000", --json]
