"""``shared_step`` and ``simulate(rebuild_every=…)``: host-side, nothing compiled."""

import pytest

import gearpd_jax as gp


def _cfg(**kw):
    return gp.SimulationConfig(diameter_mm=5.0, hole_depth_mm=10.0, excitation="sine", **kw)


def test_shared_step_is_the_finest_over_the_cases():
    cfgs = [_cfg(rpm=n, sine_freq=24 * n / 60) for n in (400.0, 1200.0)]
    dt, cadence = gp.shared_step(cfgs)
    own = [gp.build(c, n_particles=1)[2]["dt_default"] for c in cfgs]
    assert dt == pytest.approx(min(own))
    assert cadence == min(gp.build(c.replace(dt=dt), n_particles=1)[0].rebuild_every
                          for c in cfgs)
    assert gp.shared_step([cfgs[0].replace(dt=1e-7)])[0] == pytest.approx(1e-7)
    with pytest.raises(ValueError, match="configs"):
        gp.shared_step([])


def test_rebuild_every_must_be_positive():
    with pytest.raises(ValueError, match="rebuild_every"):
        gp.simulate(_cfg(duration=1e-5, settle=0.0), progress=False, rebuild_every=0)
