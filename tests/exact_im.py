"""A compact exact induction-machine model for controller tests, independent of drive_plant.

The T-circuit in the stationary frame with stator and rotor flux linkages as states, RK4
with ``n_sub`` substeps per control period, Karnopp stick/slip friction, an ideal voltage
source holding the commanded alpha-beta voltage over the period.
"""

from __future__ import annotations

import math

from drive_control.irfoc import inverse_clarke


class ExactIM:
    """Induction machine, stationary frame, flux linkages as states (exact T circuit).

    ``dpsi_s/dt = u_s - Rs i_s``, ``dpsi_r/dt = -Rr i_r + j P omega_m psi_r``,
    ``[psi_s; psi_r] = [[Ls, Lm], [Lm, Lr]] [i_s; i_r]``,
    ``T_e = 3/2 P (psi_s x i_s)``, ``J domega_m/dt = T_e - T_L - B omega_m - T_c sign``
    with Karnopp sticking at standstill (breakaway ``T_static``).
    """

    def __init__(self, p, n_sub=4):
        self.p, self.n_sub = p, n_sub
        self.x = [0.0, 0.0, 0.0, 0.0]
        self.w = 0.0
        self.stuck = True
        self.det = p.Ls * p.Lr - p.Lm ** 2

    def currents(self, x=None):
        p = self.p
        a, b, c, d = self.x if x is None else x
        return ((p.Lr * a - p.Lm * c) / self.det, (p.Lr * b - p.Lm * d) / self.det,
                (p.Ls * c - p.Lm * a) / self.det, (p.Ls * d - p.Lm * b) / self.det)

    def torque(self, x=None):
        a, b, _, _ = self.x if x is None else x
        isa, isb, _, _ = self.currents(x)
        return 1.5 * self.p.p * (a * isb - b * isa)

    def phase_currents(self):
        isa, isb, _, _ = self.currents()
        return inverse_clarke(isa, isb)

    def step(self, dt, ua, ub, T_L):
        p = self.p
        h = dt / self.n_sub
        for _ in range(self.n_sub):
            if self.stuck:
                Td = self.torque() - T_L
                dirn = math.copysign(1.0, Td) if abs(Td) > p.T_breakaway else 0.0
                self.stuck = dirn == 0.0
            else:
                dirn = math.copysign(1.0, self.w)

            def f(x, w):
                isa, isb, ira, irb = self.currents(x)
                we = p.p * w
                dx = (ua - p.Rs * isa, ub - p.Rs * isb, -p.Rr * ira - we * x[3], -p.Rr * irb + we * x[2])
                dw = 0.0 if dirn == 0.0 else (self.torque(x) - T_L - p.B * w - dirn * p.T_coulomb) / p.J
                return dx, dw

            x0, w0 = self.x, self.w
            k1, l1 = f(x0, w0)
            k2, l2 = f([x0[i] + 0.5 * h * k1[i] for i in range(4)], w0 + 0.5 * h * l1)
            k3, l3 = f([x0[i] + 0.5 * h * k2[i] for i in range(4)], w0 + 0.5 * h * l2)
            k4, l4 = f([x0[i] + h * k3[i] for i in range(4)], w0 + h * l3)
            self.x = [x0[i] + h / 6 * (k1[i] + 2 * k2[i] + 2 * k3[i] + k4[i]) for i in range(4)]
            w = w0 + h / 6 * (l1 + 2 * l2 + 2 * l3 + l4)
            if dirn != 0.0 and w * dirn <= 0.0:
                w, self.stuck = 0.0, True
            self.w = w
