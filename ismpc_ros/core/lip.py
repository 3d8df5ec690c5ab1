"""Linear Inverted Pendulum with the ZMP velocity as input and an external force for pushes.

Per axis the state is (x_c, xdot_c, x_z): CoM position, CoM velocity, ZMP position. The input is
the ZMP velocity xdot_z, held constant over each interval, and the dynamics are

    xddot_c = eta^2 (x_c - x_z) + F / m,        xdot_z = input,

which this module integrates exactly (closed form, no numerical integration).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class LipModel:
    """Exact discretization of the dynamically extended LIP (both axes share it)."""

    eta: float  # sqrt(g / z_c) [1/s]
    mass_kg: float

    def transition(self, dt_s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Matrices (A, b_input, b_force) with state+ = A state + b_input u + b_force F.

        State is (x_c, xdot_c, x_z), u the ZMP velocity [m/s], F the force [N], over dt_s [s].
        """
        eta = self.eta
        ch = math.cosh(eta * dt_s)
        sh = math.sinh(eta * dt_s)
        a = np.array(
            [
                [ch, sh / eta, 1.0 - ch],
                [eta * sh, ch, -eta * sh],
                [0.0, 0.0, 1.0],
            ]
        )
        b_input = np.array([dt_s - sh / eta, 1.0 - ch, dt_s])
        inv_m_eta2 = 1.0 / (self.mass_kg * eta * eta)
        b_force = np.array([(ch - 1.0) * inv_m_eta2, sh / (self.mass_kg * eta), 0.0])
        return a, b_input, b_force

    def step(
        self,
        state: np.ndarray,
        zmp_velocity_mps: np.ndarray,
        dt_s: float,
        force_n: np.ndarray | None = None,
    ) -> np.ndarray:
        """Advance the state of both axes by dt_s.

        Args:
            state: shape (2, 3), rows x and y, columns (com position [m], com velocity [m/s],
                zmp position [m]).
            zmp_velocity_mps: shape (2,), ZMP velocity input held over the interval.
            dt_s: interval length [s].
            force_n: shape (2,), external horizontal force on the CoM [N], constant over dt_s.

        """
        a, b_input, b_force = self.transition(dt_s)
        out = state @ a.T + np.outer(zmp_velocity_mps, b_input)
        if force_n is not None:
            out = out + np.outer(force_n, b_force)
        return out


def divergent_component(state: np.ndarray, eta: float) -> np.ndarray:
    """Divergent component of motion x_u = x_c + xdot_c / eta, per axis (shape (2,))."""
    return state[:, 0] + state[:, 1] / eta
