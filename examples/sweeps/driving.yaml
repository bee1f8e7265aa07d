# Driving: the learned formula with the speed-limit rule (10), then one fine-tune to the limit 4.
#   stlgan generate driving --seed 0 -o examples/sweeps/data/driving.npz
#   stlgan sweep examples/sweeps/driving.yaml -o sweeps/driving
command: adversarial
data: data/driving.npz
env: driving
config: ../configs/adversarial_driving.yaml
seeds: 3
after:
  eval: [evaluate, "{run}", --env, driving, -n, "1000", --seed, "10000", --json]
  limit4: [finetune, "{run}", --env, driving, --add, "G[0,57] (v_eg <= 4)", -o, "{run}/limit4", --json]
  limit4_eval: [evaluate, "{run}/limit4", --env, driving, -n, "1000", --seed, "10000", --json]
