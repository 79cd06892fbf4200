# MultiRoomN2S4 from a random walk (paper Table 1, last row): train on ONE 100-step random walk of
# left/right/forward only (no open, pickup or drop in it); evaluate on MiniGrid MultiRoom-N2-S4.
# The dataset is generated on first use. Run: adaptformer fit --config configs/multiroom.yaml
seed_everything: 0
trainer:
  max_epochs: 30                # one 100-step walk: the checkpoint is picked among epochs 20/25/30 (results/multiroom_seeds/)
  accelerator: auto
  devices: 1
  log_every_n_steps: 10
  default_root_dir: runs/multiroom
  logger:
    class_path: lightning.pytorch.loggers.CSVLogger
    init_args: {save_dir: runs/multiroom, name: adaptformer}
  callbacks:
    # one episode leaves no validation split: the rollouts run at the end of the training epoch, on
    # 60 validation maps (seeds disjoint from train and test) with the model's own planner below (a
    # method overlay's planner for LEAP), the one it is tested with
    - class_path: adaptformer.training.planner_callback.PlannerCallback
      init_args:
        env_ids: [MultiRoomN2S4]
        n_maps: 60
        n_starts: 1            # the level's own start, as the test protocol (--starts 1)
        every_n_epochs: 5
        start_epoch: 20        # epochs 20, 25, 30: ~5 min each on one thread
    - class_path: lightning.pytorch.callbacks.ModelCheckpoint
      init_args:
        monitor: val/success
        mode: max
        every_n_epochs: 5      # the epochs the PlannerCallback logs val/success
        filename: "best-{epoch}"
    # last.ckpt after every epoch (what --ckpt_path last resumes)
    - class_path: lightning.pytorch.callbacks.ModelCheckpoint
      init_args: {filename: last}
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
  # K = 4 iterations; S = 16 chains per replan (picked on validation runs:
  # results/multiroom_planner_val/); the planner plug-ins beyond the paper that Table 1's extended
  # planner adds (README, Deviations from the paper), which the validation rollouts use too
  planner:
    iterations: 4
    n_samples: 16
    execute: first
    plugins:
      warm_start: {}
      noop_explore: {scope: local, turns_last: true, turn_loops: loop, enter_cleared: true}
data:
  env: MultiRoomN2S4
  episodes: 1                  # a single random walk
  expert: random
  horizon: 8
  batch_size: 32
  val_fraction: 0.0
