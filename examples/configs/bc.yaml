# Behavioural cloning settings for `stlgan train-bc -c` (all keys optional).
epochs: 200
batch_size: 64
lr: 0.003
hidden_size: 64
num_layers: 3
val_split: 0.1      # held-out share used to keep the best epoch
