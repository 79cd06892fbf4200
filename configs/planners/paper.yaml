# The planner as the paper describes it, for every method: Algorithm 2 (every proposal taken; the
# masked NLL of the pass given tau\I, minus lambda1 H, picks the chain) and no planner plug-in.
# Each method keeps its own settings: Adaptformer samples, executes the first action and re-proposes
# goals every step; LEAP plans argmax, executes the plan open loop and takes the oracle's goal;
# LEAP without GC has no goal. Used as: adaptformer benchmark --planners paper
energy: window
accept: always
plugins: {}
