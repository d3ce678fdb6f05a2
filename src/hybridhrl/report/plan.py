"""The plan of a reproduction: which methods run on which scenario, with how many seeds.

Every method of the paper's comparison runs on both scenarios: the rule baseline (evaluated,
not trained), the two- and three-layer HybridHRL agents, flat Double DQN and the two-layer
agent without heuristic exploration (the ablation), and the two-layer agent with Algorithm 2
read as the paper's prose has it (`paper_text`: epsilon is the probability of following the
rule) beside the default reading (`paper_box`: the rule plus Gaussian noise). Beside them, two
references beyond the paper: the look-ahead planner (evaluated) and the peer learners, rejax's
PPO and PQN on the behavior level (`train.peer`). Each learned method trains its N seeds side
by side in one process (`hybridhrl train --seeds N`; a peer learner: one vmapped program).
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

from hybridhrl.agents.names import PEER_AGENTS

SCENARIOS = ("left_turn", "go_straight")
PAPER_METHODS = ("rule", "hybrid2", "hybrid3", "ddqn", "hybrid2-noheur", "hybrid2-text")
# Beyond the paper: the look-ahead planner (the causal reference, evaluated like the rule)
# and the peer learners, rejax's PPO and PQN on the behavior level (`train.peer`).
METHODS = (*PAPER_METHODS, "lookahead", *PEER_AGENTS)
EVALUATED = ("rule", "lookahead")  # methods evaluated, not trained (a policy name each)
# The methods a preset runs unless --methods says otherwise: `smoke` (the fast check of the
# pipeline) leaves out the references beyond the paper (the look-ahead plans for about 13
# minutes per 500 cases).
DEFAULT_METHODS = {"smoke": PAPER_METHODS, "quick": METHODS, "paper": METHODS}
# Methods that are a training agent with config overrides (the rest are agents themselves).
VARIANTS = {"hybrid2-text": ("hybrid2", {"exploration": {"reading": "paper_text"}})}
PRESETS = ("smoke", "quick", "paper")
DEFAULT_SEEDS = {"smoke": 2, "quick": 5, "paper": 10}
# Test cases of the SUMO transfer section (at most --episodes): SUMO runs about 4 cases/s.
SUMO_CASES = {"smoke": 20, "quick": 100, "paper": 200}
# Test cases of the targets' oracle and failure analysis (at most --episodes): the oracle rolls
# out about 60 policies per case (8 min for 500 left-turn cases on two cores, 15 go straight).
ORACLE_CASES = {"smoke": 10, "quick": 100, "paper": 500}
SUMO_FAILURES = 2  # SUMO failures rendered per policy in the transfer section
MIN_REPORTED_SEEDS = 5  # below this, the report says its intervals are indicative only

# How the report names a method (and the paper's row it stands beside, per scenario).
LABELS = {"rule": "rule", "hybrid2": "HybridHRL 2-layer", "hybrid3": "HybridHRL 3-layer",
          "ddqn": "flat Double DQN", "hybrid2-noheur": "2-layer, no heuristic exploration",
          "hybrid2-text": "2-layer, Algorithm 2 as the prose reads it (paper_text)",
          "lookahead": "look-ahead planner (causal reference)",
          "ppo": "rejax PPO, behavior level (peer learner)",
          "pqn": "rejax PQN, behavior level (peer learner)"}
PAPER_ROW = {
    "left_turn": {"rule": "Rule", "hybrid2": "HybridHRL"},
    "go_straight": {"rule": "Rule", "hybrid2": "HybridHRL 2-layer",
                    "hybrid3": "HybridHRL 3-layer"},
}


@dataclasses.dataclass(frozen=True)
class PlannedRun:
    """One row of the plan: `method` on `scenario`; learned methods train `seeds` seeds."""

    scenario: str
    method: str
    preset: str
    seeds: int

    @property
    def trains(self) -> bool:
        return self.method not in EVALUATED

    @property
    def logs_curves(self) -> bool:
        """Whether the run writes held-out curves (curves.csv): every method that
        `hybridhrl train` trains; not a peer learner, which rejax trains in one program."""
        return self.trains and self.method not in PEER_AGENTS

    @property
    def agent(self) -> str:
        """The `hybridhrl train --agent` of a learned method."""
        return VARIANTS.get(self.method, (self.method, {}))[0]

    @property
    def overrides(self) -> dict:
        """TrainConfig fields this method changes from the preset."""
        return VARIANTS.get(self.method, (self.method, {}))[1]

    @property
    def folder(self) -> Path:
        """Where the run lives, relative to the reproduction folder."""
        return Path("runs") / self.scenario / self.method

    @property
    def label(self) -> str:
        return LABELS[self.method]


def make_plan(preset: str, seeds: int | None = None, scenarios=SCENARIOS,
              methods=None) -> tuple[PlannedRun, ...]:
    """The runs of a reproduction, scenario by scenario in `methods` order (None: the
    preset's DEFAULT_METHODS)."""
    if preset not in PRESETS:
        raise ValueError(f"preset = {preset!r} must be one of {', '.join(PRESETS)}")
    methods = DEFAULT_METHODS[preset] if methods is None else methods
    n = DEFAULT_SEEDS[preset] if seeds is None else int(seeds)
    if n < 1:
        raise ValueError(f"seeds = {seeds!r} must be >= 1")
    for s in scenarios:
        if s not in SCENARIOS:
            raise ValueError(f"scenario = {s!r} must be one of {', '.join(SCENARIOS)}")
    for m in methods:
        if m not in METHODS:
            raise ValueError(f"method = {m!r} must be one of {', '.join(METHODS)}")
    return tuple(PlannedRun(s, m, preset, n) for s in scenarios for m in methods)


def headline_method(scenario: str, methods) -> str | None:
    """The HybridHRL method the report puts forward on `scenario`, among `methods`: the
    3-layer agent on go straight when it ran, else the 2-layer agent (the paper's Table I and
    II protagonists); None when neither ran."""
    order = ("hybrid3", "hybrid2") if scenario == "go_straight" else ("hybrid2",)
    return next((m for m in order if m in methods), None)
