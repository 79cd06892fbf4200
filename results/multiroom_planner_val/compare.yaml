# Planner settings of the Table 1 MultiRoomN2S4 checkpoint on 60 validation runs (README.md).
# adaptformer compare results/multiroom_planner_val --out results/multiroom_planner_val/table.md
count: runs
digits: 1
entries:
  - {path: base, label: "config planner (K=4 iterations, S=2 samples)"}
  - {path: k10, label: "K=10 iterations"}
  - {path: argmax, label: argmax}
  - {path: s8, label: "S=8 samples"}
  - {path: s16, label: "S=16 samples"}
  - {path: s32, label: "S=32 samples"}
