"""ev3bike.physics.playfloats.first_out_of_mode (PlayFloats.step_segment's first stage out of the mode, counted in
C) against the generator it replaces, index for index."""
import math

import numpy as np

from ev3bike.physics.playfloats import MODE_EDGE_MARGIN_RAD, first_out_of_mode


def _first_out_by_generator(stages, offset, b, edge):
    """The first stage not in its mode's open range, each stage tested in turn (step_segment's form before)."""
    low, high = (edge, math.inf) if offset > 0.0 else (-math.inf, -edge) if offset < 0.0 else (-b + edge, b - edge)
    return next((k for k, e in enumerate(stages) if not low < e < high), len(stages))


def test_the_first_stage_out_of_its_mode_is_the_generators_in_each_mode_with_edges_infinities_and_nans():
    """Random stages around each mode's edges, with stages on the edges themselves, infinities and NaNs mixed in
    (an infinite stage is out of the contact ranges, as the two comparisons made it), and all stages in."""
    b, edge = 0.025, MODE_EDGE_MARGIN_RAD
    rng = np.random.default_rng(8)
    specials = [edge, -edge, b - edge, -b + edge, 0.0, -0.0, math.inf, -math.inf, math.nan]
    found = set()
    for trial in range(4000):
        offset = float(rng.choice([b, -b, 0.0]))
        n = int(rng.integers(1, 40))
        centre = 0.0 if offset == 0.0 else math.copysign(0.5 * b, offset)
        stages = rng.normal(centre, [0.3 * b, 0.6 * b][trial % 2], n).tolist()
        for k in rng.integers(0, n, int(rng.integers(0, 3))):
            stages[k] = float(rng.choice(specials))
        stages = tuple(stages)
        got, want = first_out_of_mode(stages, offset, b, edge), _first_out_by_generator(stages, offset, b, edge)
        assert got == want, (stages, offset)
        found.add((offset > 0.0, offset < 0.0, want == n or ("inf" if math.isinf(stages[want]) else "finite or NaN")))
    assert len(found) == 9          # each mode: all in, the first out an infinity, and finite or a NaN
