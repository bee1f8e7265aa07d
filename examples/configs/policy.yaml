# Policy training settings for `stlgan train-policy -c` and `stlgan finetune -c` (all keys optional).
steps: 300          # Adam steps, each on a fresh batch of rollouts
batch_size: 128
lr: 0.003
objective: hinge    # hinge: Σ_k mean ReLU(margin − r̃_k);  mean: the paper's −mean min_k r̃_k
margin: 0.1
grad_clip: 1.0
hidden_size: 64     # LSTM 3 × 64 (paper appendix); only for a new policy
num_layers: 3
eval_every: 25      # keep the best policy on a fixed validation batch
eval_size: 256
