"""Topic names and message types: the one source of truth for every node and bag tool.

Names and types of the contract topics follow ``shared/design/rig-contract.md``; the
others are the project's own (documented in ``docs/architecture.md``). Types are
given as ``pkg/msg/Type`` strings so that this module needs neither rclpy nor rosbags;
:func:`ros_type` imports the rclpy class where a node needs it.
"""

from __future__ import annotations

from dataclasses import dataclass

DEFAULT_NAMESPACE = "/rig"


@dataclass(frozen=True)
class Topic:
    """One topic: its name relative to the rig namespace and its message type."""

    key: str
    relative_name: str
    msg_type: str
    meaning: str
    absolute: bool = False  # /clock and /diagnostics do not live under the namespace

    def name(self, namespace: str = DEFAULT_NAMESPACE) -> str:
        """Fully qualified topic name under ``namespace``."""
        if self.absolute:
            return "/" + self.relative_name
        ns = namespace.rstrip("/")
        return f"{ns}/{self.relative_name}"


_TOPICS = [
    # -- contract topics ---------------------------------------------------------------
    Topic("clock", "clock", "rosgraph_msgs/msg/Clock", "simulation time", absolute=True),
    Topic("phase_currents", "plant/phase_currents", "geometry_msgs/msg/Vector3Stamped",
          "measured phase currents ia, ib, ic [A] (DC: x = armature current)"),
    Topic("phase_voltages", "plant/phase_voltages", "geometry_msgs/msg/Vector3Stamped",
          "applied phase-to-neutral voltages [V] (DC: x = armature voltage), period average"),
    Topic("voltage_command", "control/voltage_command", "geometry_msgs/msg/Vector3Stamped",
          "voltage references sent to the inverter [V] (DC: x)"),
    Topic("shaft", "plant/shaft", "sensor_msgs/msg/JointState",
          "measured mechanical angle [rad] unwrapped, speed [rad/s], shaft torque [N m]"),
    Topic("load_torque_command", "load/torque_command", "geometry_msgs/msg/WrenchStamped",
          "torque the load machine is commanded to apply [N m] (wrench.torque.z)"),
    Topic("temperature_stator", "plant/temperature/stator", "sensor_msgs/msg/Temperature",
          "measured stator winding temperature [degC]"),
    Topic("temperature_rotor", "plant/temperature/rotor", "sensor_msgs/msg/Temperature",
          "measured rotor winding temperature [degC]"),
    Topic("speed_reference", "control/speed_reference", "sensor_msgs/msg/JointState",
          "speed reference [rad/s] (velocity[0])"),
    # -- project topics ----------------------------------------------------------------
    Topic("current_reference", "control/current_reference", "geometry_msgs/msg/Vector3Stamped",
          "controller current reference [A] (DC: x = armature current reference)"),
    Topic("load_torque_estimate", "estimators/load_torque", "geometry_msgs/msg/WrenchStamped",
          "estimated load torque [N m] (wrench.torque.z); wrench.force.z = estimated speed [rad/s]"),
    Topic("protection_limits", "protection/limits", "geometry_msgs/msg/Vector3Stamped",
          "x = current limit [A], y = torque enable (1 run, 0 safe state), z = energy meter / threshold [-]"),
    Topic("protection_status", "protection/status", "diagnostic_msgs/msg/DiagnosticArray",
          "supervisor state in words: OK / WARN (meter rising) / ERROR (tripped, watchdog, NaN)"),
    Topic("description", "experiment/description", "std_msgs/msg/String",
          "YAML description of the experiment: machine, parameters, gains, seed, version"),
    Topic("diagnostics", "diagnostics", "diagnostic_msgs/msg/DiagnosticArray",
          "per-node health and published-message counts", absolute=True),
    Topic("flux_coefficients_q", "estimators/flux_coefficients_q", "geometry_msgs/msg/Vector3Stamped",
          "PMSM flux estimator (seed 003 eq. (10)): x = Psi_q0, y = Psi_q6, z = Psi_q12 [V s], "
          "the q-axis EMF-flux Fourier coefficients"),
    Topic("flux_coefficients_d", "estimators/flux_coefficients_d", "geometry_msgs/msg/Vector3Stamped",
          "PMSM flux estimator: x = Psi_d6, y = Psi_d12 [V s] (d-axis EMF-flux coefficients), "
          "z = stator resistance of its current model [ohm] (nominal or online estimate, eq. (26))"),
    Topic("rfoc_currents", "control/rfoc_currents", "geometry_msgs/msg/Vector3Stamped",
          "IRFOC (seed 000 Fig. 13): x = measured i_q, y = simulated-motor i_q, z = measured i_d [A], "
          "in the simulated rotor-flux frame"),
    Topic("im_parameter_estimate", "estimators/im_parameters", "geometry_msgs/msg/Vector3Stamped",
          "IM global estimator (seed 000 Fig. 5): x = stator, y = rotor temperature [degC] of the "
          "thermal model, z = rotor resistance Rr [ohm] given to the simulated motor"),
    Topic("torque_estimate", "estimators/torque", "geometry_msgs/msg/WrenchStamped",
          "PMSM estimated torque (seed 003 eq. (13)) [N m]: wrench.torque.z from the model "
          "currents, wrench.force.z from the measured currents"),
    Topic("disturbance_estimate", "estimators/disturbance_torque", "geometry_msgs/msg/WrenchStamped",
          "disturbance observer (seed 001 eq. (9.40)): wrench.torque.z = estimated disturbance "
          "torque [N m] (opposing positive rotation), wrench.force.z = acceleration reference [rad/s^2]"),
    Topic("rotor_flux_estimate", "estimators/rotor_flux", "geometry_msgs/msg/Vector3Stamped",
          "IM Gopinath rotor-flux observer (seed 001 eqs. (9.10)-(9.15)): x, y = psi_r alpha, beta "
          "[V s] (stationary frame), z = its magnitude [V s]"),
    Topic("mras_estimate", "estimators/mras", "geometry_msgs/msg/Vector3Stamped",
          "IM MRAS speed estimator (seed 001 eq. (9.26)): x = estimated mechanical speed [rad/s], "
          "y = its rotor resistance [ohm], z = reference (voltage-model) flux magnitude [V s]"),
    Topic("speed_estimate", "estimators/instantaneous_speed", "geometry_msgs/msg/Vector3Stamped",
          "instantaneous speed observer (seed 001 eqs. (9.41)-(9.47)): x = observed speed [rad/s], "
          "y = its disturbance estimate [N m], z = inertia in use / identified [kg m^2]"),
    Topic("ident_str", "estimators/ident_str", "geometry_msgs/msg/Vector3Stamped",
          "PMSM STR-based identifier (seed 001 eq. (9.4)): x = armature inductance L [H], "
          "y = EMF constant K_e [V s], z = q-axis current prediction error [A]"),
    Topic("ident_mras", "estimators/ident_mras", "geometry_msgs/msg/Vector3Stamped",
          "PMSM MRAS-based identifier (seed 001 eqs. (9.5)-(9.9)): x = L [H], y = K_e [V s], "
          "z = q-axis current error Delta i_q [A]"),
    Topic("sensorless_voltage_model", "estimators/sensorless_voltage_model", "geometry_msgs/msg/Vector3Stamped",
          "PMSM voltage-model angle estimator (seed 001 eqs. (9.16)-(9.18)): x = electrical angle "
          "[rad] (unwrapped), y = mechanical speed [rad/s], z = gamma-axis voltage error [V]"),
    Topic("sensorless_current_model", "estimators/sensorless_current_model", "geometry_msgs/msg/Vector3Stamped",
          "PMSM current-model angle estimator (seed 001 eqs. (9.19)-(9.23)): x = electrical angle "
          "[rad] (unwrapped), y = mechanical speed [rad/s], z = gamma-axis current error [A]"),
    Topic("im_identification", "control/im_identification", "diagnostic_msgs/msg/DiagnosticArray",
          "IM self-commissioning (seed 001 Fig. 9-8): the test in progress in words; at the end the "
          "identified T circuit Rs, Rr [ohm], Lls, Llr, Lm [H] and the measured impedances"),
]

TOPICS: dict[str, Topic] = {t.key: t for t in _TOPICS}


def topic(key: str) -> Topic:
    """Look up a topic by key, with an error naming the known keys."""
    try:
        return TOPICS[key]
    except KeyError:
        raise KeyError(f"unknown topic key {key!r}; known: {', '.join(TOPICS)}") from None


def topic_name(key: str, namespace: str = DEFAULT_NAMESPACE) -> str:
    """Fully qualified name of the topic ``key`` under ``namespace``."""
    return topic(key).name(namespace)


def ros_type(msg_type: str):
    """Import the rclpy message class for ``pkg/msg/Type`` (only nodes call this)."""
    import importlib

    pkg, _, name = msg_type.split("/")
    return getattr(importlib.import_module(f"{pkg}.msg"), name)


SHAFT_JOINT_NAME = "motor_shaft"


def markdown_table(namespace: str = DEFAULT_NAMESPACE) -> str:
    """The topics as a Markdown table (docs/architecture.md carries it; a test compares)."""
    rows = ["| topic | type | meaning |", "|---|---|---|"]
    rows += [f"| `{t.name(namespace)}` | {t.msg_type.replace('/msg/', '/')} | {t.meaning} |" for t in _TOPICS]
    return "\n".join(rows) + "\n"


if __name__ == "__main__":
    print(markdown_table(), end="")
