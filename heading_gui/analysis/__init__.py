"""The paper's method in pure numpy/scipy. Never imports Qt."""

from .kfactor import band_factor, composition_pdf, composition_quantile, single_factor
from .method import AnalysisError, Prepared, analyze_run, analyze_trial, band_limits, prepare
from .results import RunResult, TrialResult, Verdict, WorstCase
from .run import Run
from .settings import Norms, Settings, SettingsError

__all__ = [
    "AnalysisError",
    "Norms",
    "Prepared",
    "Run",
    "RunResult",
    "Settings",
    "SettingsError",
    "TrialResult",
    "Verdict",
    "WorstCase",
    "analyze_run",
    "analyze_trial",
    "band_factor",
    "band_limits",
    "composition_pdf",
    "composition_quantile",
    "prepare",
    "single_factor",
]
