"""Stage 6, hierarchical ranking and force-closure selection (METHOD A6)."""

from __future__ import annotations

import numpy as np

import drake_grasp as dg
from drake_grasp.pipeline import ContactPlanner
from drake_grasp.ranking import QualityTable, hierarchical_order


def table(d, e, c, g):
    return QualityTable(*(np.asarray(x, dtype=float) for x in (d, e, c, g)))


PARAMS = dg.PipelineParameters(band_distribution=0.05, band_extension=0.2, band_curvature=1.0)


def test_serial_rule_with_bands():
    # 0 and 1 tie on I_D (within 0.05) and I_E (within 20 %): the lower I_C (1) wins even
    # though 0 has the better isotropy; 2 has the best I_E but is outside the I_D band.
    t = table(
        d=[0.10, 0.12, 0.30, 0.11],
        e=[1.00, 0.95, 5.00, 0.50],
        c=[6, 3, 3, 3],
        g=[0.9, 0.2, 0.9, 0.9],
    )
    assert list(hierarchical_order(t, PARAMS)) == [1, 0, 3, 2]


def test_isotropy_orders_the_last_band_and_index_breaks_ties():
    t = table(d=[0.1] * 4, e=[1.0] * 4, c=[3] * 4, g=[0.2, 0.5, 0.5, 0.1])
    assert list(hierarchical_order(t, PARAMS)) == [1, 2, 0, 3]


def test_zero_bands_give_a_lexicographic_order():
    params = dg.PipelineParameters(band_distribution=0.0, band_extension=0.0, band_curvature=0.0)
    rng = np.random.default_rng(3)
    d = rng.integers(0, 3, 30) / 10
    e = rng.integers(1, 4, 30).astype(float)
    c = rng.integers(0, 3, 30)
    g = rng.random(30)
    order = list(hierarchical_order(table(d, e, c, g), params))
    expected = sorted(range(30), key=lambda i: (d[i], -e[i], c[i], -g[i], i))
    assert order == expected


def test_every_candidate_is_ranked_once():
    rng = np.random.default_rng(0)
    t = table(rng.random(200), rng.random(200), rng.integers(0, 20, 200), rng.random(200))
    order = list(hierarchical_order(t, PARAMS))
    assert sorted(order) == list(range(200))


def test_force_closure_stops_at_k_and_skips_near_duplicates(sphere_object):
    planner = ContactPlanner(sphere_object)
    plan = planner.plan(3, num_grasps=4)
    report = plan.report
    assert len(plan.grasps) == 4
    assert report.force_closure_passed == 4
    assert report.force_closure_evaluated == (
        report.force_closure_passed + report.force_closure_failed
    )
    assert all(g.epsilon > 0 for g in plan.grasps)
    # Returned grasps differ by at least r_f in some contact.
    r_f = planner.hand.fingertip_radius
    for i, a in enumerate(plan.grasps):
        for b in plan.grasps[:i]:
            assert np.max(np.linalg.norm(a.points - b.points, axis=1)) >= r_f
    assert [g.rank for g in plan.grasps] == [0, 1, 2, 3]


def test_force_closure_budget_is_honoured_and_reported(box_object):
    params = dg.PipelineParameters(
        max_force_closure_evaluations=1, num_grasps=5, min_epsilon=10.0
    )  # nothing can pass
    plan = ContactPlanner(box_object, params=params).plan(3)
    assert plan.grasps == []
    assert plan.report.force_closure_evaluated <= 2  # once per opposite-point mode
    assert "budget" in plan.report.message
