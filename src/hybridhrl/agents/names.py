"""Agent and architecture names (no JAX import: the command line's --help reads them)."""

ARCHITECTURES = ("hybrid2", "hybrid3", "ddqn")
# Training agent -> its architecture. 'hybrid2-noheur' is the two-layer agent trained without
# the heuristic exploration (epsilon-greedy; the paper's ablation).
AGENT_ARCHITECTURE = {"hybrid2": "hybrid2", "hybrid3": "hybrid3", "ddqn": "ddqn",
                      "hybrid2-noheur": "hybrid2"}
AGENTS = tuple(AGENT_ARCHITECTURE)
HEURISTIC_AGENTS = ("hybrid2", "hybrid3")  # trained with the adjusted heuristic exploration
# The peer learners (rejax on the behavior level, `train.peer`): not TrainConfig agents.
PEER_AGENTS = ("ppo", "pqn")
# The distilled planner (`train.distill`): the look-ahead's GO learned into the observation.
DISTILL_AGENT = "distill"
# The layer of a trained hierarchical agent kept when paired with the rule (`agents.layers`).
PAIRED_LAYERS = ("behavior", "action")
# The policies every command that takes --policy knows by name (`evaluate.policies.POLICIES`),
# besides a checkpoint.
BUILTIN_POLICIES = ("rule", "lookahead", "scripted", "random")


def policy_choices(default: str | None) -> str:
    """'rule (default), lookahead, scripted, random' for a --policy help text."""
    return ", ".join(f"{n} (default)" if n == default else n
                     for n in sorted(BUILTIN_POLICIES, key=lambda n: n != default))
