# Driving (paper §5.3) at the driving system's own defaults (stlgan/config/defaults/driving.yaml:
# two Boolean layers, the speed-limit rule 10 conjoined; no -c), 3 seeds. Each run's policy is
# judged on 1000 fresh episodes by the expert rules, which per situation say "stops fully before
# the crosswalk" (pedestrian) and "does not stop" (none), and by the limit; then ONE
# `stlgan finetune` to the limit 4 (no expert data) and the same judgement.
#   stlgan generate driving --seed 0 -o examples/sweeps/data/driving.npz
#   stlgan sweep examples/sweeps/driving.yaml -o sweeps/driving --cpus 2
#   stlgan sweep summarise sweeps/driving --per-seed --metric 'predicates' \
#     --metric '*rules.situations.*.success_rate' --metric '*limit.success_rate'
command: adversarial
data: data/driving.npz
env: driving
seeds: 3
after:
  rules: [evaluate, "{run}", --env, driving, -n, "1000", --seed, "10000", --json]
  limit: [evaluate, "{run}", --env, driving, --formula, driving/limit10.stl, -n, "1000", --seed, "10000", --json]
  limit4: [finetune, "{run}", --env, driving, --add, "G[0,57] (v_eg <= 4)", -o, "{run}/limit4", --json]
  limit4_rules: [evaluate, "{run}/limit4", --env, driving, -n, "1000", --seed, "10000", --json]
  limit4_limit: [evaluate, "{run}/limit4", --env, driving, --formula, driving/limit4.stl, -n, "1000", --seed, "10000", --json]
