# Navigation, paper Table 1: the adversarial loop over 6 seeds at the navigation system's own
# defaults (stlgan/config/defaults/navigation.yaml: no -c), then each policy evaluated in
# distribution and fine-tuned into navigation-ood (no expert data) and evaluated there.
#   stlgan generate navigation -n 1000 --seed 0 -o examples/sweeps/data/navigation-1000.npz
#   stlgan sweep examples/sweeps/navigation.yaml -o sweeps/navigation
#   stlgan sweep summarise sweeps/navigation
command: adversarial
data: data/navigation-1000.npz
env: navigation
seeds: 6
after:
  eval: [evaluate, "{run}", --env, navigation, -n, "1000", --seed, "10000", --json]
  ood: [finetune, "{run}", --env, navigation-ood, -o, "{run}/ood", --json]
  ood_eval: [evaluate, "{run}/ood", --env, navigation-ood, -n, "1000", --seed, "10000", --json]
