# What `adaptformer benchmark --table T` runs where no flag says otherwise: the settings behind the
# committed tables. Each training itself (epochs, demonstrations, the validation planner) is its row
# config, configs/<config>.yaml; the evaluation protocol is the paper's (50 maps x 5 starts, 3 seeds x
# 50 initialisations, 150 runs). --planners and --train-seeds replace these lists for every row.
tables:
  "1": {planners: [paper, extended], train_seeds: [0]}
  "2": {planners: [paper, extended], train_seeds: [0, 1, 2]}
  demos: {planners: [config], train_seeds: [0]}
  landscape: {planners: [config], train_seeds: [0]}

# Expected minutes of one training with its rows' evaluations (both planners): the train_seconds and
# eval_seconds recorded in results/table1.json, each job one of two 1-thread lanes on a 2-core CPU
# with other work sharing the cores (an idle machine is faster). Used only to start the longest
# first under --jobs N and for the wall-time estimate of --dry-run; an ablation or variant counts as
# adaptformer. minutes_basis says what they rest on (--dry-run prints it beside its estimate);
# `--dry-run --calibrate` trains its reference for two short epochs on the machine it runs on and
# scales every entry by the seconds per batch there over the recorded ones (train_seconds / batches:
# configs/local.yaml's 10 epochs of 36 batches, start-up, validation and rollouts included).
minutes_basis:
  source: "train_seconds + eval_seconds of results/table1.json at commit ef3e9be (2026-12-17)"
  measured: each training one of two 1-thread lanes on a 2-core CPU shared with other jobs
  reference: {config: local, method: leap_no_gc, train_seconds: 206, batches: 360}
minutes:
  maze: {adaptformer: 105, leap: 58, leap_no_gc: 61}
  keycorridor: {adaptformer: 65, leap: 53, leap_no_gc: 27}
  multiroom: {adaptformer: 49, leap: 3, leap_no_gc: 2}
  seq: {adaptformer: 29, leap: 19, leap_no_gc: 15}
  local: {adaptformer: 11, leap: 8, leap_no_gc: 9}
