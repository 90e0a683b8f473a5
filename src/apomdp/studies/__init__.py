"""User studies with people: study files, counterbalancing, questionnaires, statistics, export
and report.

A study file (:mod:`~apomdp.studies.spec`, with its session length in
:mod:`~apomdp.studies.length`) names the conditions and the design; :mod:`~apomdp.studies.design`
assigns participants (block randomisation, balanced Latin squares); questionnaires are
:mod:`~apomdp.studies.instrument_defs` and :mod:`~apomdp.studies.instruments` (scoring,
Cronbach's alpha), their answers imported by :mod:`~apomdp.studies.answers`. Stored sessions
become tidy tables (:mod:`~apomdp.studies.export`), the paper's Fig. 8 and a report
(:mod:`~apomdp.studies.report`, :mod:`~apomdp.studies.analysis`) with the right tests
(:mod:`~apomdp.studies.statistics`); :mod:`~apomdp.studies.simulated` runs a study's conditions
in the simulator for comparison.
"""

from __future__ import annotations

from importlib import import_module
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:  # the names, for type checkers; at run time they load on first use
    from apomdp.studies.analysis import compare_conditions
    from apomdp.studies.answers import import_answers
    from apomdp.studies.design import balanced_latin_square, block_assignment, latin_assignment
    from apomdp.studies.export import StudyData, study_data, write_export
    from apomdp.studies.instrument_defs import Instrument
    from apomdp.studies.instruments import cronbach_alpha, score
    from apomdp.studies.length import SessionLength
    from apomdp.studies.report import fig8, write_report
    from apomdp.studies.simulated import simulated_series
    from apomdp.studies.spec import (
        Questionnaire,
        StudyCondition,
        StudySpec,
        load_study,
        parse_study,
    )
    from apomdp.studies.statistics import Comparison, adjust_p, compare_between, compare_within

#: Where each public name lives (imported on first use).
_NAMES = {
    "Comparison": "apomdp.studies.statistics",
    "Instrument": "apomdp.studies.instrument_defs",
    "Questionnaire": "apomdp.studies.spec",
    "SessionLength": "apomdp.studies.length",
    "StudyCondition": "apomdp.studies.spec",
    "StudyData": "apomdp.studies.export",
    "StudySpec": "apomdp.studies.spec",
    "adjust_p": "apomdp.studies.statistics",
    "balanced_latin_square": "apomdp.studies.design",
    "block_assignment": "apomdp.studies.design",
    "compare_between": "apomdp.studies.statistics",
    "compare_conditions": "apomdp.studies.analysis",
    "compare_within": "apomdp.studies.statistics",
    "cronbach_alpha": "apomdp.studies.instruments",
    "fig8": "apomdp.studies.report",
    "import_answers": "apomdp.studies.answers",
    "latin_assignment": "apomdp.studies.design",
    "load_study": "apomdp.studies.spec",
    "parse_study": "apomdp.studies.spec",
    "score": "apomdp.studies.instruments",
    "simulated_series": "apomdp.studies.simulated",
    "study_data": "apomdp.studies.export",
    "write_export": "apomdp.studies.export",
    "write_report": "apomdp.studies.report",
}

__all__ = [
    "Comparison",
    "Instrument",
    "Questionnaire",
    "SessionLength",
    "StudyCondition",
    "StudyData",
    "StudySpec",
    "adjust_p",
    "balanced_latin_square",
    "block_assignment",
    "compare_between",
    "compare_conditions",
    "compare_within",
    "cronbach_alpha",
    "fig8",
    "import_answers",
    "latin_assignment",
    "load_study",
    "parse_study",
    "score",
    "simulated_series",
    "study_data",
    "write_export",
    "write_report",
]


def __getattr__(name: str) -> Any:
    if name not in _NAMES:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(import_module(_NAMES[name]), name)
    globals()[name] = value
    return value
