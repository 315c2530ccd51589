"""Scenario files: presets hold the SPEC's numbers; the resolved TOML round-trips."""

from __future__ import annotations

import tomllib

import numpy as np
import pytest

from beliefsim.errors import ScenarioError
from beliefsim.scenarios import dumps, load, preset_names
from beliefsim.scenarios.schema import from_dict


@pytest.mark.parametrize("name", ["q1", "q2a", "q2b"])
def test_resolved_toml_parses_back_to_the_same_scenario(name: str) -> None:
    sc = load(name, ["filter.process_noise_scale=0.3", "seed=12345"])
    text = dumps(sc)
    again = from_dict(tomllib.loads(text), "resolved")
    assert again == sc
    assert dumps(again) == text  # a fixed point: replay writes the same bytes


def test_presets_hold_the_spec_numbers() -> None:
    assert preset_names() == ("q1", "q2a", "q2b", "slam", "slam-clutter")
    q1 = load("q1")
    m = q1.filter_motion()
    T = 0.125
    assert q1.steps == 800 and q1.dt == T
    np.testing.assert_array_equal(m.B, np.full((2, 2), 0.1 * T / 2))  # rT/2, both rows
    np.testing.assert_allclose(m.Q(np.zeros(2), np.zeros(2)), T**2 * np.diag([0.1, 0.15]))
    s = q1.filter_sensors()[0]
    np.testing.assert_array_equal(s.C, [[1, 0], [0, 2]])
    np.testing.assert_array_equal(s.noise_cov, np.diag([0.05, 0.075]))
    for name in ("q2a", "q2b"):
        sc = load(name)
        dd = sc.truth_motion()
        v, om = dd.speeds(np.array(sc.control))
        assert v == pytest.approx(0.5) and om == pytest.approx(0.05)  # 10 m circle about M
        assert sc.steps == 1006 and sc.initial_state == (10.0, 0.0, 0.0)
        np.testing.assert_array_equal(dd.noise_cov, np.diag([0.1, 0.01]))
    rb = load("q2b").filter_sensors()[0]
    np.testing.assert_array_equal(rb.landmark, [10, 10])
    np.testing.assert_array_equal(rb.noise_cov, np.diag([0.1, 0.01]))


def test_filter_noise_may_differ_from_the_truth() -> None:
    sc = load("q2b", ["filter.process_noise_scale=4", "filter.measurement_noise_scale=0.5"])
    np.testing.assert_allclose(sc.filter_motion().noise_cov, 4 * sc.truth_motion().noise_cov)
    np.testing.assert_allclose(
        sc.filter_sensors()[0].noise_cov, 0.5 * sc.truth_sensors()[0].noise_cov
    )
    given = load("q1", ["filter.process_noise_cov=[[0.2, 0.0], [0.0, 0.3]]"])
    np.testing.assert_allclose(given.filter_motion().noise_cov, np.diag([0.2, 0.3]))
    np.testing.assert_allclose(given.truth_motion().noise_cov, np.diag([0.1, 0.15]))


def test_indexed_override_and_its_errors() -> None:
    assert load("q2a", ["sensors[0].every=4"]).sensors[0].every == 4
    with pytest.raises(ScenarioError, match=r"sensors\[3\]"):
        load("q2a", ["sensors[3].every=4"])
