"""The bike's physics: bodies and inertias, Whipple matrices, the plant and its effects (PC).

    >>> from ev3bike.physics import load_params, whipple_matrices, state_space
    >>> p = load_params("lego")
    >>> ss = state_space(p, speed=0.531)
"""
from ev3bike.lazy import lazy_exports

# imported on first use (ev3bike.lazy): the ev3bike command registers `ev3bike model` at every start,
# and numpy alone is most of a --help's start-up
__all__ = lazy_exports(__name__, {
    "BikeParams": ".params", "builtin_names": ".params", "load_params": ".params", "parse_params": ".params",
    "Plant": ".plant",
    "StateSpace": ".statespace", "speed_polynomial": ".statespace", "state_space": ".statespace",
    "WhippleMatrices": ".whipple", "whipple_matrices": ".whipple",
})
