# The agent's view: the model never sees a cell the agent has not seen (docs/view.md). Demonstrations
# are recorded with the belief of what the agent saw through MiniGrid's 7x7 view (walls occlude; unseen
# cells a token of their own), the model trains on it, and planning reads the same belief, updated as
# the agent moves. An overlay on any row config and method overlay:
#   adaptformer fit --config configs/maze.yaml --config configs/profiles/agent_view.yaml
#   adaptformer benchmark --rows GoToLocalS8N7G2 --methods adaptformer leap --profile agent_view --planners paper
data:
  view: agent
