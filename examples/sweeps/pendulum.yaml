# MuJoCo InvertedPendulum with learned dynamics (paper §5.2, Table 2) at the system's own defaults
# (stlgan/config/defaults/mujoco-pendulum.yaml: the paper's loop, a refit after 2 iterations;
# no -c), 3 seeds, each policy's reward over 1000 real episodes. GAIL and the PPO expert on the
# same episodes: benchmarks/bench_mujoco.py SWEEP_DIR. Needs pip install 'stlgan[mujoco,ray]'.
#   stlgan generate mujoco-pendulum -n 1000 --seed 0 -o examples/sweeps/data/mujoco-pendulum.npz
#   stlgan sweep examples/sweeps/pendulum.yaml -o sweeps/pendulum --cpus 2
#   stlgan sweep summarise sweeps/pendulum --per-seed --metric eval.reward_mean --metric conjuncts
command: adversarial
data: data/mujoco-pendulum.npz
env: mujoco-pendulum
seeds: 3
after:
  eval: [evaluate, "{run}", --env, mujoco-pendulum, -n, "1000", --seed, "1000000", --json]
