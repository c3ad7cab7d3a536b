"""Evaluation on the virtual rig: closed-loop IK accuracy against the simulated robot.

Ground truth enters here on purpose (and only here and in tests): targets and errors come from
the simulator, never from the models' own predictions.
"""

from pipeline.config.evaluate import EvaluateConfig, evaluate_config
from pipeline.evaluate.closed_loop import (
    METHODS,
    ClosedLoop,
    MethodErrors,
    global_model,
    ik_method,
    model_label,
    run_closed_loop,
    stats,
)
from pipeline.evaluate.oracle import OracleResult, solve_oracle
from pipeline.evaluate.stage import EvaluateResult, evaluate
from pipeline.evaluate.targets import Targets, check_bundle_matches, draw_targets, shape_vector

__all__ = [
    "METHODS",
    "ClosedLoop",
    "EvaluateConfig",
    "EvaluateResult",
    "MethodErrors",
    "OracleResult",
    "Targets",
    "check_bundle_matches",
    "draw_targets",
    "evaluate",
    "evaluate_config",
    "global_model",
    "ik_method",
    "model_label",
    "run_closed_loop",
    "shape_vector",
    "solve_oracle",
    "stats",
]
