# Navigation, paper Table 1: the adversarial loop over 6 seeds at the navigation system's own
# defaults (stlgan/config/defaults/navigation.yaml: no -c). Follow-ups: each policy evaluated in
# distribution, fine-tuned into navigation-ood (no expert data) and evaluated there; the learned
# formula monitored on 500 fresh expert trajectories (`accepts.satisfied` of `accepts.n`); BC
# trained on the same demonstrations and evaluated in and out of distribution. The agreement with
# the ground truth: python benchmarks/bench_navigation.py SWEEP_DIR.
#   stlgan generate navigation -n 1000 --seed 0 -o examples/sweeps/data/navigation-1000.npz
#   stlgan generate navigation -n 500 --seed 40000 -o examples/sweeps/data/navigation-fresh.npz
#   stlgan sweep examples/sweeps/navigation.yaml -o sweeps/navigation --cpus 2
#   stlgan sweep summarise sweeps/navigation --per-seed --metric '*success_rate' --metric conjuncts \
#     --metric accepts.satisfied
command: adversarial
data: data/navigation-1000.npz
env: navigation
seeds: 6
after:
  eval: [evaluate, "{run}", --env, navigation, -n, "1000", --seed, "10000", --json]
  ood: [finetune, "{run}", --env, navigation-ood, -o, "{run}/ood", --json]
  ood_eval: [evaluate, "{run}/ood", --env, navigation-ood, -n, "1000", --seed, "10000", --json]
  accepts: [monitor, "{run}/best/formula.stl", data/navigation-fresh.npz, --expect, satisfied, --json]
  bc: [train-bc, data/navigation-1000.npz, --env, navigation, -o, "{run}/bc.pt", --seed, "{seed}", --json]
  bc_eval: [evaluate, "{run}/bc.pt", --env, navigation, -n, "1000", --seed, "10000", --json]
  bc_ood_eval: [evaluate, "{run}/bc.pt", --env, navigation-ood, -n, "1000", --seed, "10000", --json]
