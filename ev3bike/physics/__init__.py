"""The bike's physics: bodies and inertias, Whipple matrices, the plant and its effects (PC).

    >>> from ev3bike.physics import load_params, whipple_matrices, state_space
    >>> p = load_params("lego")
    >>> ss = state_space(p, speed=0.531)
"""
from .params import BikeParams, builtin_names, load_params, parse_params
from .plant import Plant
from .statespace import StateSpace, speed_polynomial, state_space
from .whipple import WhippleMatrices, whipple_matrices

__all__ = ["BikeParams", "Plant", "StateSpace", "WhippleMatrices", "builtin_names", "load_params",
           "parse_params", "speed_polynomial", "state_space", "whipple_matrices"]
