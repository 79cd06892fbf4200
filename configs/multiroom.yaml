# MultiRoomN2S4 from a random walk (paper Table 1, last row): train on ONE 100-step random walk of
# left/right/forward only (no open, pickup or drop in it); evaluate on MiniGrid MultiRoom-N2-S4.
# The dataset is generated on first use. Run: adaptformer fit --config configs/multiroom.yaml
seed_everything: 0
trainer:
  max_epochs: 20                # one 100-step walk: picked on validation runs by epoch (results/multiroom_seeds/)
  accelerator: auto
  devices: 1
  log_every_n_steps: 10
  default_root_dir: runs/multiroom
  logger:
    class_path: lightning.pytorch.loggers.CSVLogger
    init_args: {save_dir: runs/multiroom, name: adaptformer}
  callbacks:
    # one episode leaves no validation split: keep the last checkpoint, evaluate with `adaptformer test`
    - class_path: lightning.pytorch.callbacks.ModelCheckpoint
      init_args: {save_last: true}
model:
  d_model: 128
  n_layers: 3
  n_heads: 4
  policy_head: gaussian
  max_goals: 4
  masked_copies: 4             # masked copies per window (of horizon 8); all 8 is Algorithm 1 exactly, 2x slower
  plugins:
    goal_augmentation: {}
    discriminator: {lambda2: 0.1}
    entropy: {beta: 1.0, lr: 0.01, init_lambda: 1.0}
  goal_source: augmentation
  planner: {iterations: 4, n_samples: 2, execute: first}   # K, S: CPU-sized; energy passes dominate planning time
data:
  env: MultiRoomN2S4
  episodes: 1                  # a single random walk
  expert: random
  horizon: 8
  batch_size: 32
  val_fraction: 0.0
