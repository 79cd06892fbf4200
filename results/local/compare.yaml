# GoToLocal, every method with the configs' planner, deterministic and stochastic actions (README.md).
# adaptformer compare results/local --out results/local/table.md
by: env
label: env
digits: 1
show: [std, spl, stall]
rows: [GoToLocalS8N7, GoToLocalS8N7 stochastic, GoToLocalS8N7G2, GoToLocalS8N7G2 stochastic]
paper: [adaptformer, leap, leap_no_gc]   # the paper has no single-goal row
entries:
  - {label: Adaptformer, paths: [adaptformer-stoch0, adaptformer-stoch0.2]}
  - {label: LEAP, paths: [leap-stoch0, leap-stoch0.2]}
  - {label: LEAP⊖GC, paths: [leap_no_gc-stoch0, leap_no_gc-stoch0.2]}
