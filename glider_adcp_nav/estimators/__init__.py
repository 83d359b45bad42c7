"""Estimators: post-dive batch solvers and the onboard sliding-window estimator.

Submodules are imported explicitly (``from glider_adcp_nav.estimators.inverse import
solve_two_profile_inverse``) so this package stays cheap to import.
"""

from .result import DiveSolution, SolutionStatus, Track

__all__ = ["DiveSolution", "SolutionStatus", "Track"]
