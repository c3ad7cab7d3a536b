"""validate: k-fold cross-validation of order against number of regions, reports, selection.

See :mod:`pipeline.validate.study` (the study), :mod:`pipeline.validate.summary` (selection
and crossover), :mod:`pipeline.validate.report` and :mod:`pipeline.validate.figure` (outputs),
:mod:`pipeline.validate.run` (the whole stage, idempotent); the ``[validate]`` table is read
by :mod:`pipeline.config.validate`.
"""

from pipeline.validate.run import ValidateResult, validate_file
from pipeline.validate.study import (
    CV_COLUMNS,
    DEFAULT_REGIONS,
    StudyConfig,
    StudyResult,
    fold_of,
    run_study,
)
from pipeline.validate.summary import Selection, Summary, summarise

__all__ = [
    "CV_COLUMNS",
    "DEFAULT_REGIONS",
    "Selection",
    "StudyConfig",
    "StudyResult",
    "Summary",
    "ValidateResult",
    "fold_of",
    "run_study",
    "summarise",
    "validate_file",
]
