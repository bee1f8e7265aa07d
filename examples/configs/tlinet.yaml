# TLINet for `stlgan infer demos.npz -c examples/configs/tlinet.yaml`.
# n_features and horizon are taken from the data when left out. Every key is optional;
# unknown keys are errors. See docs/inference.md for what each one means.
predicate: coordinate        # a·y_c − b per module (or "linear": aᵀy − b)
n_predicates: null           # default 2·n_features: each feature once as y_c > θ and once as y_c < θ
temporal:                    # innermost first; the last is evaluated at t = 0
  - {type: learned, tau: 2.0}
boolean:                     # bottom-up; the last has width 1
  - {width: 1, type: learned}
beta: 2.5                    # sparse-softmax temperature (raised to the soundness bound if needed)
h: 1.0
normalize: true              # robust per-feature scaling; thresholds are decoded in real units
straight_through: true       # decoded structure in the forward pass, soft gradients backward
dtype: float64
lr: 0.1
type_lr_scale: 0.1           # operator types κ learn at lr · 0.1
epochs: 200
batch_size: 64
margin_weight: 0.001         # β1 (margin reward −β1·ε)
bimodal_weight: 0.1          # β2 (Σ θ(1−θ) on κ's and p's)
l2_weight: 0.0
eval_every: 10               # decoded-formula accuracy every 10 epochs (checkpoint selection)
val_split: 0.2
