"""Layer 2: kinematics (exact and as published), Jacobians, singularities, workspace, mobility."""

from helideck.kinematics.exact import (
    BatchFK,
    BatchIK,
    ExactKinematics,
    FKResult,
    IKResult,
    Status,
    WarmFK,
    check_design,
)

__all__ = ["BatchFK", "BatchIK", "ExactKinematics", "FKResult", "IKResult", "Status", "WarmFK", "check_design"]
