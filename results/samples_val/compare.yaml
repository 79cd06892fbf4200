# Gibbs chains per replan (S) on validation maps (README.md).
# adaptformer compare results/samples_val --out results/samples_val/table.md
digits: 0
entries:
  - {path: GoToObjMazeS4G2Close_s2, label: "GoToObjMazeS4G2Close, S=2"}
  - {path: GoToObjMazeS4G2Close_s8, label: "GoToObjMazeS4G2Close, S=8"}
  - {path: GoToObjMazeS4G1_s2, label: "GoToObjMazeS4G1, S=2"}
  - {path: GoToObjMazeS4G1_s8, label: "GoToObjMazeS4G1, S=8"}
  - {path: KeyCorridorS3R3_s2, label: "KeyCorridorS3R3, S=2"}
  - {path: KeyCorridorS3R3_s8, label: "KeyCorridorS3R3, S=8"}
