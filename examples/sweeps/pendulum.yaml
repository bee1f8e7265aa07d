# MuJoCo InvertedPendulum with learned dynamics (needs the extras: pip install 'stlgan[mujoco,ray]').
#   stlgan generate mujoco-pendulum -n 1000 --seed 0 -o examples/sweeps/data/mujoco-pendulum.npz
#   stlgan sweep examples/sweeps/pendulum.yaml -o sweeps/pendulum
command: adversarial
data: data/mujoco-pendulum.npz
env: mujoco-pendulum
seeds: 3
after:
  eval: [evaluate, "{run}", --env, mujoco-pendulum, -n, "100", --seed, "1000000", --json]
