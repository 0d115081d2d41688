"""``gearpd gradient``: the estimate it prints is the library's at the design its options set,
each estimator's own options reach it, and bad input is refused naming the option before any
simulation runs."""

import json
import math

import numpy as np
import pytest

import gearpd_jax.design.estimators as est_mod
from gearpd_jax.cli import app as cli
from gearpd_jax.design.estimators import GradientEstimate, estimate_gradient
from gearpd_jax.design.objective import DesignSpec

SMALL = ["--excitation", "sine", "--seeds", "2", "--settle", "1e-3", "--duration", "1e-3",
         "--diameter-mm", "4", "--hole-depth-mm", "10", "--hole-diameter-mm", "10",
         "--no-progress"]


def test_json_is_the_library_estimate_at_the_options_design(capsys):
    """fd in e with a 10 % step on a small shaker case: the printed gradient, s.e., value and
    cost are those of ``estimate_gradient`` called directly on the same design and ensemble."""
    assert cli.main(["gradient", *SMALL, "--vary", "restitution", "--restitution", "0.6",
                     "--step-rel", "0.1", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    spec = DesignSpec(rpm=600.0, load_class=4, excitation="sine", seeds=(0, 1), settle=1e-3,
                      duration=1e-3, config={"hole_depth_mm": 10.0, "hole_diameter_mm": 10.0})
    ref = estimate_gradient("fd", spec, (4.0, 0.6, 0.6), ("restitution",), h_rel=0.1)
    assert out["estimator"] == "fd" and out["vary"] == ["restitution"]
    assert out["gradient"]["restitution"] == pytest.approx(float(ref.grad[0]), rel=1e-12)
    assert out["stderr"]["restitution"] == pytest.approx(float(ref.stderr[0]), rel=1e-12)
    assert out["value"] == pytest.approx(ref.value, rel=1e-12) == out["dissipated_per_cycle_J"]
    assert out["value"] > 0 and out["stderr"]["restitution"] > 0
    assert out["cost_simulation_equivalents"] == 3.0 == ref.cost
    assert out["stencil"] == {"restitution": "central"}
    assert out["estimator_options"] == {"h_rel": 0.1, "step_rel": 0.1}
    assert out["units"] == {"restitution": "J per mesh cycle"}
    assert out["wall_s"] > 0 and out["settle_s"] == pytest.approx(ref.settle_s)
    # the readable form carries the same figures
    assert cli.main(["gradient", *SMALL, "--vary", "restitution", "--restitution", "0.6",
                     "--step-rel", "0.1"]) == 0
    text = capsys.readouterr().out
    assert f"{ref.grad[0]:12.4g}".strip() in text and "3 simulation-equivalents" in text


def _spy(seen):
    def fake(name, spec, x, vary, problem=None, **opts):
        seen.append({"name": name, "x": tuple(x), "vary": tuple(vary), "opts": opts,
                     "problem": problem, "seeds": spec.seeds, "rpm": spec.rpm,
                     "config": spec.config})
        k = len(vary)
        return GradientEstimate(2e-4, np.arange(1.0, k + 1), np.full(k, 0.1), 1.5, name,
                                tuple(vary), settle_s=0.05, n_particles=57.0)
    return fake


@pytest.mark.parametrize("extra, name, opts", [
    (["--estimator", "windowed", "--window-start", "transported", "--windows", "3",
      "--window-blocks", "5"], "windowed", {"start": "transported", "windows": 3, "window_blocks": 5}),
    (["--estimator", "spsa", "--directions", "6", "--step-rel", "0.02"], "spsa",
     {"directions": 6, "c_rel": 0.02}),
    (["--estimator", "forward"], "forward", {}),
])
def test_each_estimators_options_reach_it(monkeypatch, capsys, extra, name, opts):
    seen = []
    monkeypatch.setattr(est_mod, "estimate_gradient", _spy(seen))
    argv = ["gradient", *SMALL, "--seeds", "3", "--rpm", "900", "--fill", "0.5", "--vary",
            "diameter,friction", "--preset", "xiao2016", "--json", *extra]
    assert cli.main(argv) == 0
    out = json.loads(capsys.readouterr().out)
    (call,) = seen
    assert call["name"] == name and call["vary"] == ("diameter", "friction")
    assert call["x"] == (4.0, 0.5, 0.7, 0.3) and call["seeds"] == (0, 1, 2) and call["rpm"] == 900
    assert call["config"]["gear_preset"] == "xiao2016"
    assert {k: v for k, v in call["opts"].items() if k != "client"} == opts
    assert ("client" in call["opts"]) == (name == "spsa")  # fd and spsa may run on a cluster
    assert out["gradient"] == {"diameter": 1.0, "friction": 2.0}
    assert out["units"] == {"diameter": "J per mesh cycle per mm", "friction": "J per mesh cycle"}
    assert out["value_stderr"] is None  # not known: null, not NaN, in strict JSON
    assert out["n_particles"] == 57.0 and out["settle_s"] == 0.05
    assert not any(isinstance(v, float) and not math.isfinite(v) for v in out.values())


@pytest.mark.parametrize("extra, flag", [
    (["--estimator", "nope"], "--estimator"),
    (["--vary", "colour"], "--vary:"),
    (["--vary", ","], "--vary:"),
    (["--vary", "fill,fill"], "--vary:"),
    (["--windows", "3"], "--windows:"),
    (["--estimator", "spsa", "--window-start", "transported"], "--window-start:"),
    (["--estimator", "spsa", "--directions", "0"], "--directions:"),
    (["--estimator", "windowed", "--window-blocks", "0"], "--window-blocks:"),
    (["--estimator", "forward", "--step-rel", "0.1"], "--step-rel:"),
    (["--seeds", "1"], "--seeds:"),
    (["--gear-holes", "6,8"], "--gear-holes:"),
    (["--fill", "1.5"], "--fill:"),
    (["--diameter-mm", "-3"], "--diameter-mm:"),
    (["--estimator", "forward", "--rpm", "600,1200"], "--estimator:"),
])
def test_bad_input_is_refused_naming_the_option(monkeypatch, capsys, extra, flag):
    seen = []
    monkeypatch.setattr(est_mod, "estimate_gradient", _spy(seen))
    try:
        rc = cli.main(["gradient", *SMALL, *extra])
    except SystemExit as e:  # argparse's own checks (choices)
        rc = e.code
    err = capsys.readouterr().err
    assert rc == 2 and flag in err, err
    assert seen == []  # refused before any estimate


def test_every_design_variable_has_a_unit():
    """Every variable --vary accepts has the unit the JSON's ``units`` divides by."""
    from gearpd_jax.cli.gradient import VARIABLE_UNITS
    from optimize._cli import VARY

    assert set(VARIABLE_UNITS) == set(VARY)
