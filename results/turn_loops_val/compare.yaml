# `turn_loops`, then `enter_cleared` and `turn_loops=cell` on top, on validation maps; LEAP with the same
# exploration settings in leap/ (README.md).
# adaptformer compare results/turn_loops_val --out results/turn_loops_val/table.md
digits: 1
entries:
  - {path: GoToObjMazeS4G2_base, label: "GoToObjMazeS4G2, without"}
  - {path: GoToObjMazeS4G2_turn_loops, label: "GoToObjMazeS4G2, turn_loops"}
  - {path: GoToObjMazeS4G2_enter_cleared, label: "GoToObjMazeS4G2, turn_loops + enter_cleared"}
  - {path: GoToObjMazeS4G2_retrained, label: "GoToObjMazeS4G2, turn_loops + enter_cleared, retrained checkpoint"}
  - {path: GoToObjMazeS4G2_loop_cell, label: "GoToObjMazeS4G2, turn_loops + enter_cleared + loop_scope=cell, retrained checkpoint"}
  - {path: GoToObjMazeS4G2Close_base, label: "GoToObjMazeS4G2Close, without"}
  - {path: GoToObjMazeS4G2Close_turn_loops, label: "GoToObjMazeS4G2Close, turn_loops"}
  - {path: GoToObjMazeS4G2Close_enter_cleared, label: "GoToObjMazeS4G2Close, turn_loops + enter_cleared"}
  - {path: GoToObjMazeS4G2Close_retrained, label: "GoToObjMazeS4G2Close, turn_loops + enter_cleared, retrained checkpoint"}
  - {path: GoToObjMazeS4G2Close_loop_cell, label: "GoToObjMazeS4G2Close, turn_loops + enter_cleared + loop_scope=cell, retrained checkpoint"}
  - {path: GoToObjMazeS4G1_base, label: "GoToObjMazeS4G1, without"}
  - {path: GoToObjMazeS4G1_turn_loops, label: "GoToObjMazeS4G1, turn_loops"}
  - {path: GoToObjMazeS4G1_enter_cleared, label: "GoToObjMazeS4G1, turn_loops + enter_cleared"}
  - {path: GoToObjMazeS4G1_retrained, label: "GoToObjMazeS4G1, turn_loops + enter_cleared, retrained checkpoint"}
  - {path: GoToObjMazeS4G1_loop_cell, label: "GoToObjMazeS4G1, turn_loops + enter_cleared + loop_scope=cell, retrained checkpoint"}
  - {path: MultiRoomN2S4_base, label: "MultiRoomN2S4, without"}
  - {path: MultiRoomN2S4_turn_loops, label: "MultiRoomN2S4, turn_loops"}
  - {path: MultiRoomN2S4_enter_cleared, label: "MultiRoomN2S4, turn_loops + enter_cleared"}
  - {path: MultiRoomN2S4_retrained, label: "MultiRoomN2S4, turn_loops + enter_cleared, retrained checkpoint"}
  - {path: MultiRoomN2S4_loop_cell, label: "MultiRoomN2S4, turn_loops + enter_cleared + loop_scope=cell, retrained checkpoint"}
  - {path: KeyCorridorS3R3_base, label: "KeyCorridorS3R3, without"}
  - {path: KeyCorridorS3R3_turn_loops, label: "KeyCorridorS3R3, turn_loops"}
  - {path: KeyCorridorS3R3_enter_cleared, label: "KeyCorridorS3R3, turn_loops + enter_cleared"}
  - {path: KeyCorridorS3R3_retrained, label: "KeyCorridorS3R3, turn_loops + enter_cleared, retrained checkpoint"}
  - {path: KeyCorridorS3R3_loop_cell, label: "KeyCorridorS3R3, turn_loops + enter_cleared + loop_scope=cell, retrained checkpoint"}
  # LEAP (its Table 1 checkpoints, oracle goals, open-loop plans) with the same exploration settings
  - {path: leap/GoToObjMazeS4G2, label: "GoToObjMazeS4G2, LEAP with explore_noops, noop_scope=local, turns_last, turn_loops, enter_cleared"}
  - {path: leap/GoToObjMazeS4G2Close, label: "GoToObjMazeS4G2Close, LEAP with explore_noops, noop_scope=local, turns_last, turn_loops, enter_cleared"}
  - {path: leap/GoToObjMazeS4G1, label: "GoToObjMazeS4G1, LEAP with explore_noops, noop_scope=local, turns_last, turn_loops, enter_cleared"}
  - {path: leap/MultiRoomN2S4, label: "MultiRoomN2S4, LEAP with explore_noops, noop_scope=local, turns_last, turn_loops, enter_cleared"}
  - {path: leap/KeyCorridorS3R3, label: "KeyCorridorS3R3, LEAP with explore_noops, noop_scope=local, turns_last, turn_loops, enter_cleared"}
pairs:  # the episodes the second setting turned from failure into success (won) and back (lost)
  - {a: GoToObjMazeS4G2_base, b: GoToObjMazeS4G2_turn_loops, label: "turn_loops against without"}
  - {a: GoToObjMazeS4G2_turn_loops, b: GoToObjMazeS4G2_enter_cleared, label: "turn_loops + enter_cleared against turn_loops"}
  - {a: GoToObjMazeS4G2_enter_cleared, b: GoToObjMazeS4G2_retrained, label: "turn_loops + enter_cleared, retrained checkpoint against turn_loops + enter_cleared"}
  - {a: GoToObjMazeS4G2_retrained, b: GoToObjMazeS4G2_loop_cell, label: "turn_loops + enter_cleared + loop_scope=cell, retrained checkpoint against turn_loops + enter_cleared, retrained checkpoint"}
  - {a: GoToObjMazeS4G2Close_base, b: GoToObjMazeS4G2Close_turn_loops, label: "turn_loops against without"}
  - {a: GoToObjMazeS4G2Close_turn_loops, b: GoToObjMazeS4G2Close_enter_cleared, label: "turn_loops + enter_cleared against turn_loops"}
  - {a: GoToObjMazeS4G2Close_enter_cleared, b: GoToObjMazeS4G2Close_retrained, label: "turn_loops + enter_cleared, retrained checkpoint against turn_loops + enter_cleared"}
  - {a: GoToObjMazeS4G2Close_retrained, b: GoToObjMazeS4G2Close_loop_cell, label: "turn_loops + enter_cleared + loop_scope=cell, retrained checkpoint against turn_loops + enter_cleared, retrained checkpoint"}
  - {a: GoToObjMazeS4G1_base, b: GoToObjMazeS4G1_turn_loops, label: "turn_loops against without"}
  - {a: GoToObjMazeS4G1_turn_loops, b: GoToObjMazeS4G1_enter_cleared, label: "turn_loops + enter_cleared against turn_loops"}
  - {a: GoToObjMazeS4G1_enter_cleared, b: GoToObjMazeS4G1_retrained, label: "turn_loops + enter_cleared, retrained checkpoint against turn_loops + enter_cleared"}
  - {a: GoToObjMazeS4G1_retrained, b: GoToObjMazeS4G1_loop_cell, label: "turn_loops + enter_cleared + loop_scope=cell, retrained checkpoint against turn_loops + enter_cleared, retrained checkpoint"}
  - {a: MultiRoomN2S4_base, b: MultiRoomN2S4_turn_loops, label: "turn_loops against without"}
  - {a: MultiRoomN2S4_turn_loops, b: MultiRoomN2S4_enter_cleared, label: "turn_loops + enter_cleared against turn_loops"}
  - {a: MultiRoomN2S4_enter_cleared, b: MultiRoomN2S4_retrained, label: "turn_loops + enter_cleared, retrained checkpoint against turn_loops + enter_cleared"}
  - {a: MultiRoomN2S4_retrained, b: MultiRoomN2S4_loop_cell, label: "turn_loops + enter_cleared + loop_scope=cell, retrained checkpoint against turn_loops + enter_cleared, retrained checkpoint"}
  - {a: KeyCorridorS3R3_base, b: KeyCorridorS3R3_turn_loops, label: "turn_loops against without"}
  - {a: KeyCorridorS3R3_turn_loops, b: KeyCorridorS3R3_enter_cleared, label: "turn_loops + enter_cleared against turn_loops"}
  - {a: KeyCorridorS3R3_enter_cleared, b: KeyCorridorS3R3_retrained, label: "turn_loops + enter_cleared, retrained checkpoint against turn_loops + enter_cleared"}
  - {a: KeyCorridorS3R3_retrained, b: KeyCorridorS3R3_loop_cell, label: "turn_loops + enter_cleared + loop_scope=cell, retrained checkpoint against turn_loops + enter_cleared, retrained checkpoint"}
