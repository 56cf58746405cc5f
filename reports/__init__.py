"""The interface layer: scenario files in; command line, JSON, Markdown/HTML and figures out."""
from .load import BUILTIN_SCENARIOS, ScenarioError, builtin_path, load_scenario, parse_scenario

__all__ = ["BUILTIN_SCENARIOS", "ScenarioError", "builtin_path", "load_scenario", "parse_scenario"]
