"""A third-party-style plant FMU for swap tests: other names, angles in degrees.

Same physics as Heli3Dof (it reuses the helicopter math), but its ports are ``u_front``,
``u_back`` [V], ``torque_pitch``, ``torque_travel`` [N.m], and ``elev_deg``, ``pitch_deg``,
``travel_deg`` [deg] with rates ``elev_rate`` ... [deg/s]. ``fail_at`` [s] makes doStep
return False (fmi2Discard) from that time on; negative = never.
"""

from __future__ import annotations

import math

from helicosim_core.plant import HeliPlant, PlantParams
from helicosim_fmi.slave import TableSlave, Var

R2D = 180.0 / math.pi

VARIABLES = (
    Var("u_front", "input", "Real", 0.0, "V", "front motor"),
    Var("u_back", "input", "Real", 0.0, "V", "back motor"),
    Var("torque_pitch", "input", "Real", 0.0, "N.m", "pitch disturbance", min=-0.5, max=0.5),
    Var("torque_travel", "input", "Real", 0.0, "N.m", "travel disturbance"),
    Var("elev_deg", "output", "Real", -27.5, "deg", "elevation"),
    Var("pitch_deg", "output", "Real", 0.0, "deg", "pitch"),
    Var("travel_deg", "output", "Real", 0.0, "deg", "travel"),
    Var("elev_rate", "output", "Real", 0.0, "deg/s", "elevation rate"),
    Var("pitch_rate", "output", "Real", 0.0, "deg/s", "pitch rate"),
    Var("travel_rate", "output", "Real", 0.0, "deg/s", "travel rate"),
    Var("start_elev_deg", "parameter", "Real", -27.5, "deg", "initial elevation"),
    Var("fail_at", "parameter", "Real", -1.0, "s", "time from which doStep fails; < 0 never"),
)


class HeliDeg(TableSlave):
    description = "3-DOF helicopter with angles in degrees (swap-test model)"
    VARIABLES = VARIABLES

    def make_model(self):
        return HeliPlant(PlantParams(eps0=self.start_elev_deg / R2D))

    def model_outputs(self, initial):
        y = self.model.outputs()
        return {
            "elev_deg": y["eps"] * R2D,
            "pitch_deg": y["theta"] * R2D,
            "travel_deg": y["psi"] * R2D,
            "elev_rate": y["eps_dot"] * R2D,
            "pitch_rate": y["theta_dot"] * R2D,
            "travel_rate": y["psi_dot"] * R2D,
        }

    def model_step(self, t, h):
        if self.fail_at >= 0 and t >= self.fail_at - 1e-12:
            raise ValueError(f"sensor fault injected at t = {t:.3f} s")
        m = self.model
        m.Vf, m.Vb, m.F_theta, m.F_psi = self.u_front, self.u_back, self.torque_pitch, self.torque_travel
        m.advance(h)
