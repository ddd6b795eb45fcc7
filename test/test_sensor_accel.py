"""The velocity fit's cache against a fresh estimator (no cache, sums started anew) fed the same samples:
whatever the order of adds and queries, a cached estimate is the one the samples give now. A stale entry
(a sample added inside its window, or dropped from it) would differ by the noise, ~1 m/s; rounding of the
running sums differs by ~1e-13."""

from __future__ import annotations

import math

from hypothesis import given, settings
from hypothesis import strategies as st

from gyrocompass_sim.sensor.accel import AccelerationEstimator

NS = 1_000_000_000

steps = st.lists(
    st.tuples(
        st.integers(20_000_000, 1_500_000_000),  # next sample after 0.02-1.5 s (irregular, gaps)
        st.floats(-20.0, 20.0),
        st.floats(-20.0, 20.0),
        st.lists(st.integers(-8_000_000_000, 500_000_000), min_size=1, max_size=4),  # queries around it
    ),
    min_size=5,
    max_size=120,
)


def _same(a, b) -> bool:
    if a is None or b is None:
        return a is b
    values = (a.v_east, a.v_north, a.a_east, a.a_north)
    others = (b.v_east, b.v_north, b.a_east, b.a_north)
    close = all(math.isclose(x, y, rel_tol=1e-9, abs_tol=1e-9) for x, y in zip(values, others, strict=True))
    return close and (a.ready, a.centred, a.samples) == (b.ready, b.centred, b.samples)


@settings(max_examples=150, deadline=None)
@given(steps, st.sampled_from([1, 2]), st.sampled_from([2.0, 4.0]))
def test_cached_estimates_equal_a_fresh_estimator(stream, order, window):
    cached = AccelerationEstimator(window, order)
    samples, t = [], 1_700_000_000 * NS
    previous_queries: list[int] = []
    for gap, v_east, v_north, offsets in stream:
        t += gap
        cached.add(t, v_east, v_north)
        samples.append((t, v_east, v_north))
        queries = [t + offset for offset in offsets] + previous_queries  # revisit the last step's stamps
        previous_queries = queries[: len(offsets)]
        fresh = AccelerationEstimator(window, order)
        for stamp, ve, vn in samples:
            fresh.add(stamp, ve, vn)
        for stamp in queries:
            # the flags alone (support_at, before and after the fit is cached) are the fit's
            assert fresh.support_at(stamp) == cached.support_at(stamp)
            assert _same(cached.estimate_at(stamp), fresh.estimate_at(stamp)), (stamp - t) / NS
            est = fresh.estimate_at(stamp)
            assert est is not None and cached.support_at(stamp) == (est.ready, est.centred, est.samples)
