"""Trajectory prediction on maps of dynamics: EgoNeMo-HMP, CLiFF-LHMP, constant velocity.

Every predictor takes a MoDField and NaN-padded observed histories ``(P, T_obs, 2)`` and
returns ``(P, k, H, 2)`` futures; ``metrics`` scores them (ADE/FDE), ``tracks`` cuts
evaluation windows out of raw tracks, ``evaluate`` runs a predictor over windows.
"""

from __future__ import annotations

from egonemo.predict.fields import GridField
from egonemo.predict.hmp import HMPConfig, predict_trajectories, rollout_hmp

__all__ = ["GridField", "HMPConfig", "predict_trajectories", "rollout_hmp"]
