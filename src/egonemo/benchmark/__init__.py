"""``egonemo benchmark``: the paper's tables (Tables 1–4, S3–S6) on any dataset, in one command.

EgoNeMo's presets and inputs, the site-specific maps it competes with (NeMo-map, a CLiFF-map
built from observations, BFF), the floor and the ceiling, scored with the paper's NLLs per
split, per zone and per frame, and the trajectory predictors; written as Markdown, CSV and one
HTML page. Finished cells are reused on a rerun (see :mod:`egonemo.benchmark.store`).
"""

from egonemo.benchmark.config import TABLES, BenchmarkConfig
from egonemo.benchmark.run import BenchmarkResult, run_benchmark

__all__ = ["TABLES", "BenchmarkConfig", "BenchmarkResult", "run_benchmark"]
