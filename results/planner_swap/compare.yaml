# LEAP's checkpoints planned with Adaptformer's planner, beside both methods with their own planners (README.md).
# adaptformer compare results/planner_swap --out results/planner_swap/table.md
# Table 1's rows: results/table1_before_plugins (its LEAP rows) and results/subgoal/paper_method (its Adaptformer
# rows before sub-goal dropout was the default, the paper's method, as the LEAP checkpoints were compared with);
# the second run: results/table1_rerun, whose maze and KeyCorridor LEAP checkpoints are the ones tested here
# (its MultiRoom row is of an earlier config, 300 epochs, and it has no LEAP there: left out).
title: "LEAP planned with Adaptformer's planner (test rows, success %)"
tables:
  - by: env
    digits: 1
    episodes: true
    rows: [GoToLocalS8N7G2, GoToObjMazeS4G2, GoToObjMazeS4G2Close, GoToObjMazeS4G1, GoToSeqS5R2, KeyCorridorS3R3,
           MultiRoomN2S4]
    entries:
      - label: LEAP, Adaptformer's planner
        name: swapped
        paths: [GoToObjMazeS4G2/results.json, GoToObjMazeS4G2Close/results.json, GoToObjMazeS4G1/results.json,
                KeyCorridorS3R3/table1.json, GoToSeqS5R2/table1.json, GoToLocalS8N7G2/table1.json,
                MultiRoomN2S4/af_planner_test/results.json]
        method: leap
      - label: LEAP, own planner (second run)
        path: ../table1_rerun/table1.json
        method: leap
        envs: [GoToObjMazeS4G2, GoToObjMazeS4G2Close, GoToObjMazeS4G1, KeyCorridorS3R3]
      - {label: "LEAP, own planner (Table 1)", path: ../table1_before_plugins/table1.json, method: leap}
      - label: Adaptformer without sub-goal dropout, own planner (second run)
        path: ../table1_rerun/table1.json
        method: adaptformer
        envs: [GoToObjMazeS4G2, GoToObjMazeS4G2Close, GoToObjMazeS4G1, KeyCorridorS3R3]
      - label: Adaptformer without sub-goal dropout, own planner (Table 1 then)
        path: ../subgoal/paper_method/table1.json
        method: adaptformer
  - intro: "MultiRoomN2S4, LEAP's checkpoint (Table 1's LEAP training), on the validation and the test runs:"
    by: env
    label: runs
    episodes: true
    rows: [MultiRoomN2S4 val, MultiRoomN2S4]
    entries:
      - label: LEAP's own planner (argmax, horizon open loop) + Table 1's Adaptformer flags, 16 chains
        paths: [../multiroom_seeds/leap_row_planner/val/results.json, ../multiroom_seeds/leap_row_planner/test/results.json]
      - label: Adaptformer's whole planner (sampled, first action executed) + the flags, 16 chains
        paths: [MultiRoomN2S4/af_planner_val/results.json, MultiRoomN2S4/af_planner_test/results.json]
      - {label: "LEAP's own planner + warm_start, 16 chains", path: MultiRoomN2S4/warm_start_val/results.json}
      - {label: "LEAP's own planner + explore_noops, noop_scope=local, 16 chains", path: MultiRoomN2S4/explore_noops_val/results.json}
  - intro: >-
      GoToObjMazeS4G2, Adaptformer's maze checkpoint (the maze command retrained, best epoch 10) with its
      own planner and:
    label: goals
    count: episodes
    columns: [success]
    entries:
      - {label: "its own goal proposals (Table 1's setting)", path: adaptformer_G2/own_goals}
      - {label: "the oracle goal (nearest remaining goal, no sub-goal)", path: adaptformer_G2/oracle_goal}
  - intro: "GoToObjMazeS4G2, the first 20 maps (100 episodes), Adaptformer's planner:"
    label: model
    columns: [success, episodes]
    rows: [GoToObjMazeS4G2]
    entries:
      - {label: Adaptformer (the retrained maze checkpoint above), path: adaptformer_G2/own_goals, maps: 20}
      - {label: "LEAP, Adaptformer's planner", path: GoToObjMazeS4G2, maps: 20}
      - label: Adaptformer trained with `--override model.policy_head=categorical`
        path: adaptformer_G2/categorical
      - label: >-
          Adaptformer trained with `--override model.use_subgoal=false`, planned with the augmentation's
          sub-goal token (before the planner dropped it for such a model)
        path: adaptformer_G2/no_subgoal
      - label: Adaptformer trained with `--override model.use_subgoal=false`, planned without a sub-goal, as trained
        path: adaptformer_G2/no_subgoal_fixed
