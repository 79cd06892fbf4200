# `--planner plugins.noop_explore.turns_last=true` against the same settings without it, on validation maps
# (README.md). adaptformer compare results/turns_last_val --out results/turns_last_val/table.md
digits: 1
entries:
  - {path: GoToObjMazeS4G2Close_base, label: "GoToObjMazeS4G2Close, uniform draw"}
  - {path: GoToObjMazeS4G2Close_turns_last, label: "GoToObjMazeS4G2Close, turns_last"}
  - {path: GoToObjMazeS4G1_base, label: "GoToObjMazeS4G1, uniform draw"}
  - {path: GoToObjMazeS4G1_turns_last, label: "GoToObjMazeS4G1, turns_last"}
  - {path: MultiRoomN2S4_base, label: "MultiRoomN2S4, uniform draw"}
  - {path: MultiRoomN2S4_turns_last, label: "MultiRoomN2S4, turns_last"}
  - {path: KeyCorridorS3R3_base, label: "KeyCorridorS3R3, uniform draw"}
  - {path: KeyCorridorS3R3_turns_last, label: "KeyCorridorS3R3, turns_last"}
  # MultiRoom settings tried on top of turns_last (not kept: 1 run of 60 either way)
  - {path: MultiRoomN2S4_turns_last_plan_length_horizon, label: "MultiRoomN2S4, turns_last, plan_length=horizon"}
  - {path: MultiRoomN2S4_turns_last_temperature_0.7, label: "MultiRoomN2S4, turns_last, temperature=0.7"}
pairs:  # the episodes turns_last turned from failure into success (won) and back (lost)
  - {a: GoToObjMazeS4G2Close_base, b: GoToObjMazeS4G2Close_turns_last, label: turns_last against uniform draw}
  - {a: GoToObjMazeS4G1_base, b: GoToObjMazeS4G1_turns_last, label: turns_last against uniform draw}
  - {a: MultiRoomN2S4_base, b: MultiRoomN2S4_turns_last, label: turns_last against uniform draw}
  - {a: KeyCorridorS3R3_base, b: KeyCorridorS3R3_turns_last, label: turns_last against uniform draw}
