# ---
# jupyter:
#   jupytext:
#     formats: py:percent
# ---

# %% [markdown]
# # 1. Gear parameters: the equivalent carrier vs speed
#
# The paper (Xiao et al. 2016, Sec. 3) reduces the gear body to a one-degree-of-freedom carrier
# whose mass Me, stiffness Ke and damping Ce depend on speed (Eqs. 7–12, Tables 1, 2, 5, Fig. 7).
# This notebook tabulates them with `gearpd_jax` and overlays the published tables.
#
# Quick setting (`GEARPD_QUICK=1`, used by the tests): a coarse speed grid. Full setting: 25 rpm
# steps, a few seconds on a 2-core CPU.

# %%
import os

import numpy as np

import gearpd_jax as gp
from gearpd_jax import setup_jax  # noqa: E402
from gearpd_jax.gear import paper as _paper

setup_jax()  # float64 and the XLA:CPU flag the engine was measured with

QUICK = os.environ.get("GEARPD_QUICK") == "1"
rpm = np.arange(0.0, 1201.0, 200.0 if QUICK else 25.0)

# %% [markdown]
# ## The table (`gearpd gear-params --rpm 0:1200:100` prints the same)

# %%
for n in rpm[:: max(1, len(rpm) // 7)]:
    c = gp.gear.carrier_params_at(float(n))
    print(f"{n:6.0f} rpm  Me {float(c.mass):7.4f} kg  Ke {float(c.stiffness):8.1f} N/m  "
          f"Ce {float(c.damping):7.4f} N·s/m")

# %% [markdown]
# ## Against the paper
# Ke and Ce follow Eq. 12 and match Tables 2 and 5; Me follows Eq. 10 to 800 rpm (Table 1) and
# Table 5's quadratic from 1000 rpm (the two published Me fits disagree above 800 rpm).

# %%
worst = max(
    abs(float(gp.gear.carrier_params_at(float(n)).stiffness) / k - 1)
    for n, k in zip(_paper.TABLE5_RPM, _paper.TABLE5_KE_N_PER_M)
)
print(f"largest relative deviation from Table 5's Ke: {100 * worst:.2f} %")
assert worst < 0.015

# %%
from gearpd_jax.plot import plot_carrier_params  # noqa: E402

fig = plot_carrier_params(rpm)
out = os.environ.get("GEARPD_FIGURES", "docs/figures")
os.makedirs(out, exist_ok=True)
fig.savefig(os.path.join(out, "01_gear_parameters.png"), dpi=120)
