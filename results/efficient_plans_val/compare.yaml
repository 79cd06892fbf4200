# Sampler settings against path length on validation maps (README.md).
# adaptformer compare results/efficient_plans_val --out results/efficient_plans_val/table.md
digits: 0
count: episodes
columns: [success, spl, length, stall, command]
pairs:
  - {a: extended, b: extended_s8, label: "S=8 against S=2"}
  - {a: extended, b: extended_temp0.7, label: "temperature 0.7 against 1"}
entries:
  - {path: paper, label: "paper preset (K=4, S=2)"}
  - {path: paper_s8, label: "paper preset, S=8"}
  - {path: extended, label: "extended preset (K=4, S=2)"}
  - {path: extended_s8, label: "extended, S=8"}
  - {path: extended_k8, label: "extended, K=8"}
  - {path: extended_temp0.7, label: "extended, temperature 0.7"}
  - {path: extended_temp0.5, label: "extended, temperature 0.5"}
