# What `adaptformer benchmark --table T` runs where no flag says otherwise: the settings behind the
# committed tables. Each training itself (epochs, demonstrations, the validation planner) is its row
# config, configs/<config>.yaml; the evaluation protocol is the paper's (50 maps x 5 starts, 3 seeds x
# 50 initialisations, 150 runs). --planners and --train-seeds replace these lists for every row.
tables:
  "1": {planners: [paper, extended], train_seeds: [0]}
  "2": {planners: [paper, extended], train_seeds: [0, 1, 2]}
  demos: {planners: [config], train_seeds: [0]}
  landscape: {planners: [config], train_seeds: [0]}

# Expected minutes of one training with its rows' evaluations (both planners), as one of two 1-thread
# lanes on a 2-core CPU, from the recorded runs. Used only to start the longest first under --jobs N
# and for the wall-time estimate of --dry-run; an ablation counts as adaptformer.
minutes:
  maze: {adaptformer: 55, leap: 45, leap_no_gc: 33}
  keycorridor: {adaptformer: 38, leap: 31, leap_no_gc: 22}
  multiroom: {adaptformer: 25, leap: 4, leap_no_gc: 3}
  seq: {adaptformer: 18, leap: 12, leap_no_gc: 10}
  local: {adaptformer: 7, leap: 6, leap_no_gc: 6}
