"""Differentiable simulation: a pure rollout, gradient estimators, and optax tuning.

Modules: ``rollout`` (the traced scan with checkpointing), ``estimators`` (pathwise
replay, relaxed mean-field bonds, score function), ``differentiate`` (the entry points
re-exported here), ``tune`` (optax fits), ``cli`` (``nanogel tune``).
"""

from .differentiate import ensemble_sensitivities, jacobian, value_and_grad
from .estimators import ESTIMATORS, KINETIC

__all__ = ["ESTIMATORS", "KINETIC", "ensemble_sensitivities", "jacobian", "value_and_grad"]
