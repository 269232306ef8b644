"""The client against a running tiptrack service."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from tiptrack_client import Client, ProblemError, to_arrays
from tiptrack_client._client import load_request


def test_crane_plan_gives_numpy_arrays_that_track_the_reference(client: Client, examples: Path) -> None:
    plan = client.crane_plan(load_request(str(examples / "crane-plan-test1-circle-8s.json")))
    t = plan["t"]
    assert isinstance(t, np.ndarray) and t.dtype == float
    for name in ("x", "y", "vx", "vy", "ax", "ay"):
        assert isinstance(plan["platform"][name], np.ndarray)
        assert plan["platform"][name].shape == t.shape
    # The metric is what it says: the error recomputed from the returned samples is the metric
    # (measured on the verification's finer grid) to within one percent, and never above it.
    ref, sim = plan["load_reference"], plan["load_simulated"]
    err = np.hypot(sim["x"] - ref["x"], sim["y"] - ref["y"])
    metric = plan["metrics"]["max_tracking_error"]
    assert 0.99 * metric <= err.max() <= metric * (1 + 1e-9)
    # Complex numbers come back as a complex array.
    poles = plan["internal_dynamics_poles"]
    assert isinstance(poles, np.ndarray) and poles.dtype == complex
    assert np.all(poles.real < 0) or np.all(np.abs(poles) < 1.0)
    assert isinstance(plan["metrics"]["within_limits"], bool)
    assert plan.raw["t"][0] == 0.0


def test_problem_json_is_raised_with_the_pointers(client: Client) -> None:
    with pytest.raises(ProblemError) as e:
        client.crane_plan({"crane": {"cable_length": -1}})
    assert e.value.status == 422
    assert "/crane/load_mass" in e.value.pointers
    assert all(err.detail for err in e.value.errors)
    with pytest.raises(ProblemError) as e:
        client.crane_plan('{"crane": ')
    assert e.value.status == 400


def test_csv_table_matches_the_json(client: Client, examples: Path) -> None:
    request = load_request(str(examples / "crane-plan-test1-circle-8s.json"))
    plan = client.crane_plan(request)
    table = client.csv("crane/plan", request)
    assert table.header[0].startswith("t")
    assert table.data.shape == (plan["t"].size, len(table.header))
    np.testing.assert_allclose(table.data[:, 0], plan["t"], rtol=0, atol=1e-12)
    # The second column is the platform's x position, whatever its unit suffix.
    assert table.header[1].startswith("platform_x")
    np.testing.assert_allclose(table.data[:, 1], plan["platform"]["x"], rtol=1e-12, atol=1e-15)


def test_shapers_and_the_other_endpoints_answer(client: Client, examples: Path) -> None:
    s = client.shapers({"kind": "mzv", "modes": [{"frequency": 40.0, "damping_ratio": 0.1}]})
    amplitudes = np.array([i["amplitude"] for i in s.raw["impulses"]])
    assert amplitudes.sum() == pytest.approx(1.0, abs=1e-12)
    # Klipper's MZV: impulses at 0, 3/8 and 3/4 of the damped period.
    td = 1.0 / (40.0 * np.sqrt(1 - 0.01))
    times = np.array([i["time"] for i in s.raw["impulses"]])
    np.testing.assert_allclose(times, [0.0, 0.375 * td, 0.75 * td], rtol=1e-12, atol=1e-15)
    r = client.receptance_design(load_request(str(examples / "receptance-design-test1.json")))
    assert isinstance(r, dict) and r.raw


def test_to_arrays_converts_nested_values() -> None:
    v = to_arrays({"a": [1, 2.5, None], "m": [[1, 2], [3, 4]], "z": [{"re": 1, "im": -1}], "s": "x", "e": []})
    assert v["a"].dtype == float and np.isnan(v["a"][2])
    assert v["m"].shape == (2, 2)
    assert v["z"][0] == 1 - 1j
    assert v["s"] == "x" and v["e"] == []
    assert json.dumps({"ok": True})


def test_feedforward_verdict_and_warnings_from_the_headers(client: Client, examples: Path) -> None:
    request = load_request(str(examples / "feedforward-contract.json"))
    ff = client.feedforward(request)
    measured = ff["metrics"]["max_tracking_error"]
    assert ff.verdict.within_limits is True
    assert ff.verdict.max_tracking_error == measured
    # A bound below what the verification measured is missed; strict refuses it at its pointer.
    request["limits"] = {"max_tracking_error": 0.5 * measured}
    table = client.csv("feedforward", request)
    assert table.verdict.within_limits is False
    assert table.verdict.violations == ["max_tracking_error"]
    with pytest.raises(ProblemError) as e:
        client.feedforward(request, strict=True)
    assert e.value.status == 422 and e.value.pointers == ["/limits/max_tracking_error"]
    # The thesis's crane plan at 16 ms warns once (aliasing), one entry however many commas.
    plan = client.crane_plan(load_request(str(examples / "crane-plan-test1-circle-8s.json")))
    assert len(plan.verdict.warnings) == len(plan.raw["settings"]["warnings"]) == 1
    assert plan.verdict.warnings[0].startswith("aliasing")
