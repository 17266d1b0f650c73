"""Voltage-source H-bridge on a DC link: average model over one control period.

Two operating states:

**Gates enabled.** The bridge applies the period average of its PWM output, the reference
limited to the DC link, plus an optional voltage error that follows the sign of the current
(dead time and device forward drop, the contract's ``dead_time`` effect):

.. math::

    v_a = \\operatorname{clip}\\big(\\operatorname{clip}(v^*, -V_{dc}, V_{dc}) + \\Delta v,
          -V_{dc}, V_{dc}\\big), \\qquad
    \\Delta v = -\\operatorname{sign}(i_a)\\,(2\\,t_d f_{pwm} V_{dc} + V_{device})

The factor 2 counts the two legs of the H-bridge, each of which loses ``t_d`` of volt-seconds
once per PWM period. The sign is the sign of the current at the start of the period (0 when
the current is exactly zero); a current reversing inside the period keeps the start-of-period
error for the rest of that period. With the defaults ``dead_time = V_device = 0`` the error
is off.

**Gates blocked** (``enable = False``, the safe state, zero commanded torque). All four
devices are off; a current can only flow through the freewheeling diodes, which connect the
armature to the DC link *against* the current:

.. math::

    v_a = -\\operatorname{sign}(i_a)\\,V_{dc} \\quad (i_a \\ne 0), \\qquad
    v_a = \\operatorname{clip}(K_e\\,\\omega_m, -V_{dc}, V_{dc}) \\quad (i_a = 0).

So a current decays to zero and then stays zero (open circuit; the terminal voltage is the
back-EMF) as long as ``|Ke omega_m| <= V_dc``; above that (overspeed) the diodes conduct and
the machine brakes into the DC link (uncontrolled rectifier). The DC link is an ideal
voltage source (it absorbs regenerated energy).

The blocked state is non-smooth: the current must stop *exactly* at zero. That is an event
inside the motor integrator, so the plant hands the blocked state to
:meth:`drive_plant.dc_motor.DCMotor.advance` (``blocked_vdc=V_dc``), which implements
:meth:`HBridgeConverter.blocked_voltage` with a zero-current clamp. This module holds the
definitions; the motor integrator holds the event handling.
"""

from __future__ import annotations

from drive_core.errors import ParameterError
from drive_core.machines import ConverterParams

from .plant_kernels import applied_voltage, voltage_error


class HBridgeConverter:
    """Average model of a four-quadrant H-bridge (see the module docstring).

    Parameters
    ----------
    params : ConverterParams
        ``V_dc`` [V], ``f_pwm`` [Hz], ``dead_time`` [s], ``V_device`` [V].
    """

    def __init__(self, params: ConverterParams):
        if not isinstance(params, ConverterParams):
            raise ParameterError(f"converter: expected ConverterParams, got {type(params).__name__}")
        self.params = params
        self.V_dc = params.V_dc
        #: magnitude of the current-dependent voltage error [V]
        self.dv_error = 2.0 * params.dead_time * params.f_pwm * params.V_dc + params.V_device
        if self.dv_error >= params.V_dc:
            raise ParameterError(
                f"converter.dead_time: voltage error 2 t_d f_pwm V_dc + V_device = {self.dv_error:g} V "
                f"must be below V_dc = {params.V_dc:g} V")

    def voltage_error(self, i_a: float) -> float:
        """Dead-time and device-drop voltage error [V] for current ``i_a`` [A] (0 at ``i_a = 0``)."""
        return voltage_error(float(i_a), self.dv_error)

    def applied_voltage(self, v_ref: float, i_a: float) -> float:
        """Average armature voltage [V] applied over a period with the gates enabled.

        Parameters
        ----------
        v_ref : float
            Voltage reference [V] (finite; the plant refuses non-finite references before).
        i_a : float
            Armature current at the start of the period [A] (sign of the dead-time error).

        Compiled once: :func:`drive_plant.plant_kernels.applied_voltage`.
        """
        return applied_voltage(float(v_ref), float(i_a), self.V_dc, self.dv_error)

    def blocked_voltage(self, i_a: float, emf: float) -> float:
        """Terminal voltage [V] with the gates blocked (diode bridge on the DC link).

        Parameters
        ----------
        i_a : float
            Armature current [A].
        emf : float
            Back-EMF ``Ke * omega_m`` [V].

        Returns
        -------
        float
            ``-sign(i_a) V_dc`` while a current flows; ``clip(emf, -V_dc, V_dc)`` at zero
            current (open circuit below the DC link, diode conduction above it).
        """
        vdc = self.V_dc
        if i_a > 0.0:
            return -vdc
        if i_a < 0.0:
            return vdc
        return vdc if emf > vdc else (-vdc if emf < -vdc else emf)
