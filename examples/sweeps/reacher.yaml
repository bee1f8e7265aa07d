# MuJoCo Reacher with learned dynamics (paper §5.2, Table 2) at the system's own defaults
# (stlgan/config/defaults/mujoco-reacher.yaml: the counterexample-guided loop, the expert
# objective, a refit after every iteration; no -c), 3 seeds, each policy's reward over 1000
# real episodes. GAIL and the PPO expert on the same episodes: benchmarks/bench_mujoco.py
# SWEEP_DIR. Needs pip install 'stlgan[mujoco,ray]'.
#   stlgan generate mujoco-reacher -n 1000 --seed 0 -o examples/sweeps/data/mujoco-reacher.npz
#   stlgan sweep examples/sweeps/reacher.yaml -o sweeps/reacher --cpus 2
#   stlgan sweep summarise sweeps/reacher --per-seed --metric eval.reward_mean --metric conjuncts
command: adversarial
data: data/mujoco-reacher.npz
env: mujoco-reacher
seeds: 3
after:
  eval: [evaluate, "{run}", --env, mujoco-reacher, -n, "1000", --seed, "1000000", --json]
