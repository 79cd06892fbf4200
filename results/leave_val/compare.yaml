# `--planner plugins.reach.rule=leave` on validation maps of the go-to rows (README.md).
# adaptformer compare results/leave_val --out results/leave_val/table.md
digits: 1
entries:
  - {path: GoToObjMazeS4G2Close, label: "GoToObjMazeS4G2Close, reach=leave"}
  - {path: GoToObjMazeS4G1, label: "GoToObjMazeS4G1, reach=leave"}
  - {path: MultiRoomN2S4, label: "MultiRoomN2S4, reach=leave"}
