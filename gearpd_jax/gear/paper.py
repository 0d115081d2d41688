"""The reference study's published numbers (Xiao et al., J. Sound Vib. 366 (2016) 62–80).

Used to overlay figures and as regression targets; see ``shared/paper-notes.md`` for their flaws
(Table 5's Me is not Eq. 10; Eq. 10 holds only to 800 rpm).
"""

from typing import Any

#: Table 3: load class -> driven-gear torque, N·m.
LOAD_CLASSES: dict[int, float] = {1: 2.0, 2: 4.0, 3: 8.0, 4: 16.0, 5: 34.0, 6: 60.0, 7: 96.0}

TABLE1_RPM = (0, 100, 200, 300, 400, 500, 600, 700, 800)
TABLE1_ME_KG = (1.643, 1.699, 1.852, 2.062, 2.273, 2.438, 2.546, 2.586, 2.486)
TABLE2_KE_N_PER_M = tuple(1e3 * v for v in (3.8502, 4.0425, 4.5937, 5.4240, 6.3902, 7.3352, 8.1792, 8.8345, 8.9740))
TABLE2_CE_N_S_PER_M = (0.1591, 0.1658, 0.1845, 0.2115, 0.2411, 0.2675, 0.2886, 0.3023, 0.2987)
TABLE5_RPM = (200, 400, 600, 800, 1000, 1200)
TABLE5_ME_KG = (1.9496, 2.2594, 2.4692, 2.5790, 2.5890, 2.4990)
TABLE5_KE_N_PER_M = tuple(1e3 * v for v in (4.5942, 6.3852, 8.1959, 8.9909, 7.7349, 3.3924))
TABLE5_CE_N_S_PER_M = (0.1850, 0.2401, 0.2896, 0.2988, 0.2329, 0.0572)

#: Driven-gear motion at 600 rpm from the paper's Adams model (Sec. 3.2–3.3, Figs. 9–11), by load
#: class: mean speed (°/s), the speed range within one mesh period (°/s), mean |α| (°/s²).
ADAMS_600RPM: dict[int, dict[str, Any]] = {
    3: {
        "mean_speed_deg_s": 3587.9,
        "speed_range_deg_s": [3505.0, 3640.0],
        "mean_abs_accel_deg_s2": 9.04e5,
    },
    7: {
        "mean_speed_deg_s": 3598.6,
        "speed_range_deg_s": [3470.0, 3830.0],
        "mean_abs_accel_deg_s2": 1.04e6,
    },
}

#: DEM results of Sec. 4 (Figs. 16–19), qualitative: the dissipation peaks at about 0.0215 s
#: (Fig. 16); total dissipation is largest at 4–5 mm for every load class (Fig. 18) and every
#: speed 200–1200 rpm (Fig. 19).
DEM_PEAK_TIME_S = 0.0215
DEM_OPTIMUM_DIAMETER_MM = (4.0, 5.0)

#: The experiment (Sec. 5, Eq. 17): the dampers cut the acceleration by about 20 % at 600 rpm and
#: by more than 30 % at 1200 rpm; best measured diameter 4 mm (5 mm in the paper's simulation).
EXPERIMENT_DE = {600: 0.20, 1200: 0.30}
EXPERIMENT_DE_LOWER_BOUND = {1200}  # "more than"
EXPERIMENT_BEST_DIAMETER_MM = 4.0
SIMULATION_BEST_DIAMETER_MM = 5.0

#: Teeth of both gears of the paper's pair (Sec. 3.1).
TEETH = 24


def mesh_period(rpm: float, teeth: int = TEETH) -> float | None:
    """The mesh period ``60 / (z n)``, s, of a gear with ``teeth`` teeth at ``rpm`` rev/min;
    None at rest (``rpm <= 0``)."""
    return 60.0 / (teeth * float(rpm)) if rpm > 0 else None
