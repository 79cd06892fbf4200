# Adaptformer trained without the sub-goal token or with sub-goal dropout, beside Table 1 and LEAP (README.md).
# adaptformer compare results/subgoal --out results/subgoal/table.md
title: "Adaptformer's sub-goal token: hidden, or dropped from half the training windows"
tables:
  - intro: >-
      Written by `adaptformer compare results/subgoal`. Success %, each with the planner named; the
      Adaptformer variants with Table 1's protocol, planner flags and episodes; stall rates in brackets.
      The commands below give the wall minutes of the row's training (shared by the rows of its config)
      and of its evaluation, each run as one of two 1-thread lanes on 2 cores.
    by: env
    digits: 1
    show: [stall]
    paper: [adaptformer]
    episodes: true
    entries:
      # Table 1's Adaptformer rows before sub-goal dropout became the default (the paper's method)
      - {label: "Adaptformer, paper's method (Table 1 then)", path: paper_method/table1.json, method: adaptformer}
      - {label: "without sub-goal (`model.use_subgoal=false`)", path: no_subgoal, commands: true}
      - {label: "sub-goal dropout 0.5 (`model.subgoal_dropout=0.5`)", path: dropout, commands: true}
      - {label: "sub-goal dropout 0.5, training seed 1 (`seed_everything=1`)", path: dropout_seed1, commands: true}
      - {label: "sub-goal dropout 0.5, training seed 2 (`seed_everything=2`)", path: dropout_seed2, commands: true}
      - label: LEAP, own planner (Table 1)
        path: ../table1_before_plugins/table1.json
        method: leap
        show: []
      - label: LEAP, Adaptformer's planner
        paths: [../planner_swap/GoToObjMazeS4G2/results.json, ../planner_swap/GoToObjMazeS4G2Close/results.json,
                ../planner_swap/GoToObjMazeS4G1/results.json, ../planner_swap/KeyCorridorS3R3/table1.json,
                ../planner_swap/GoToSeqS5R2/table1.json, ../planner_swap/GoToLocalS8N7G2/table1.json,
                ../planner_swap/MultiRoomN2S4/af_planner_test/results.json]
        method: leap
        show: []
