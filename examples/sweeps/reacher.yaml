# MuJoCo Reacher with learned dynamics, refitted after every iteration (docs/mujoco.md).
#   stlgan generate mujoco-reacher -n 1000 --seed 0 -o examples/sweeps/data/mujoco-reacher.npz
#   stlgan sweep examples/sweeps/reacher.yaml -o sweeps/reacher
command: adversarial
data: data/mujoco-reacher.npz
env: mujoco-reacher
config: ../configs/adversarial_reacher.yaml
seeds: 3
options:
  refit-every: 1
after:
  eval: [evaluate, "{run}", --env, mujoco-reacher, --formula, "{run}/best/formula.stl", -n, "1000", --seed, "1000000", --json]
