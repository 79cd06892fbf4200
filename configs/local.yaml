# GoToLocalS8N7G2 (paper Table 1, trajectory planning): train on 500 BabyAI-bot demonstrations of
# single-goal GoToLocalS8N7 (8x8 room, 7 distractors); evaluate on two-goal GoToLocalS8N7G2.
# The dataset is generated on first use. Run: adaptformer fit --config configs/local.yaml
seed_everything: 0
trainer:
  max_epochs: 10               # the budget of the committed tables; global_step counts both optimizers' steps
  accelerator: auto
  devices: 1
  log_every_n_steps: 10
  default_root_dir: runs/local
  logger:
    class_path: lightning.pytorch.loggers.CSVLogger
    init_args: {save_dir: runs/local, name: adaptformer}
  callbacks:
    - class_path: adaptformer.training.planner_callback.PlannerCallback
      init_args:
        env_ids: [GoToLocalS8N7G2]
        n_maps: 10             # held-out validation maps (seeds disjoint from train and test)
        every_n_epochs: 10     # rollouts are the slow part of validation
        planner: {iterations: 2, n_samples: 1}
    - class_path: lightning.pytorch.callbacks.ModelCheckpoint
      init_args:
        monitor: val/success   # select by planning success: val NLL rises while success still improves
        mode: max
        every_n_epochs: 10    # the epochs the PlannerCallback logs val/success
        filename: "best-{epoch}"
    # last.ckpt after every epoch (what --ckpt_path last resumes); the monitored callback's own
    # save_last writes it only when val/success improves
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
  planner: {iterations: 4, n_samples: 2, execute: first}   # K, S: CPU-sized; energy passes dominate planning time
data:
  env: GoToLocalS8N7
  episodes: 500
  expert: bot
  horizon: 8
  batch_size: 64
