"""The street simulator: procedural campus streets, traffic, a SICK LMS291 laser, a camera,
written as a ROS 2 bag with ground truth (the project's embedded default log source)."""

from trackstamp.sim.simulate import SCENARIOS, SimSummary, scenario_names, simulate_log

__all__ = ["SCENARIOS", "SimSummary", "scenario_names", "simulate_log"]
