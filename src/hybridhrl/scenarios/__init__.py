"""The paper's two scenarios (paper §IV-A): randomized scenes, goals and target-vehicle roles."""

from hybridhrl.scenarios.base import SCENARIO_NAMES, SceneParams, Task, get_scenario

__all__ = ["SCENARIO_NAMES", "SceneParams", "Task", "get_scenario"]
