"""Seed 001 §9.2.2 and §9.3.2 on the rig's induction motor: identification, V/f boost and
dead-time compensation, slip-frequency sensorless control (Figs. 9-8, 9-9, 9-16).

Drivers that connect the pure cores to the rig's IM core
(:class:`drive_plant.induction_motor.InductionMotor`), its inverter with dead time
(:class:`drive_plant.im_plant.ThreePhaseInverter`, average model) and its sensors
(:class:`drive_plant.sensors.CurrentADC`, :class:`~drive_plant.sensors.IncrementalEncoder`),
with the rig's lockstep timing: the controller sees the currents sampled at ``t_k`` and the
phase voltages applied on average over the period before, and its references act over
``(t_k, t_{k+1})``.

* :func:`run_identification` -- the autonomous identification of
  :mod:`drive_estimators.equivalent_circuit_identification` run by the drive on its motor.
* :func:`vf_torque_sweep` -- the torque of V/f operation against speed at a given slip
  frequency, the shaft held by the load machine (Fig. 9-9).
* :func:`slip_drive_speeds` -- the steady speed of the slip-frequency sensorless drive
  (9.24)-(9.25) against load at a speed command (Fig. 9-16).

``python -m drive_rig.im_identification_figures [--out DIR] [--only ident|vf|slip]`` writes
``im_ident_errors.png``/``.md``, ``im_vf_torque_speed.png``/``.md`` and
``im_slip_speed_accuracy.png``/``.md`` into ``DIR`` (default ``docs/figures``).
"""

from __future__ import annotations

import argparse
import dataclasses
import math
from pathlib import Path

import numpy as np

from drive_control.slip_frequency_sensorless import SlipFrequencySensorlessDrive
from drive_control.vf_control import (VfConfig, VfController, dead_time_compensation,
                                      dead_time_voltage_error)
from drive_core.errors import ParameterError
from drive_core.machines import MachineSpec, load_machine
from drive_estimators.equivalent_circuit_identification import (EquivalentCircuitIdentification,
                                                                IdentificationConfig,
                                                                IdentificationResult)
from drive_plant.im_plant import ThreePhaseInverter, inverse_clarke
from drive_plant.induction_motor import InductionMotor, default_substeps
from drive_plant.sensors import CurrentADC, IncrementalEncoder

MACHINE = "aeg_eam90sy4"
#: inverter dead time and device drop of the demonstrations [s, V]: 12.1 V per leg on 556 V
DEAD_TIME = 2.0e-6
V_DEVICE = 1.0


def rig_spec(machine: str | MachineSpec = MACHINE, dead_time: float = DEAD_TIME,
             V_device: float = V_DEVICE) -> MachineSpec:
    """The machine with the inverter's dead time and device drop set."""
    spec = load_machine(machine) if not isinstance(machine, MachineSpec) else machine
    if spec.machine != "induction":
        raise ParameterError(f"im_identification: needs an induction machine, got {spec.machine!r}")
    return dataclasses.replace(spec, converter=spec.converter.replace(dead_time=dead_time,
                                                                      V_device=V_device))


def rated_phase_amplitude(spec: MachineSpec) -> float:
    """Rated phase voltage amplitude ``sqrt(2/3) V_line,rms`` [V]."""
    return spec.rated.V * math.sqrt(2.0 / 3.0)


# --------------------------------------------------------------------------- identification
def run_identification(spec: MachineSpec, config: IdentificationConfig | None = None,
                       voltage: str = "applied", compensate: bool = False, noise: bool = True,
                       seed: int = 0) -> IdentificationResult:
    """The drive identifies its own motor (seed 001 Fig. 9-8) on the IM core.

    Parameters
    ----------
    spec : MachineSpec
        The plant (truth): parameters, inverter (dead time), sensors.
    config : IdentificationConfig, optional
        Test settings (default: rated voltage and current of ``spec``).
    voltage : str
        What the identification takes as the voltage: ``"applied"`` (the rig's
        ``phase_voltages``, the inverter's average) or ``"reference"`` (its own command, as
        a drive without voltage sensing does).
    compensate : bool
        Add the dead-time feed-forward of :mod:`drive_control.vf_control` to the references.
    noise : bool
        Current ADC with the machine file's noise and 16-bit quantisation, encoder counts;
        False: exact currents and angle.
    seed : int
        Seed of the noise.
    """
    if voltage not in ("applied", "reference"):
        raise ParameterError(f"run_identification: voltage must be 'applied' or 'reference', "
                             f"got {voltage!r}")
    P = spec.parameters
    if config is None:
        config = IdentificationConfig(V_noload=rated_phase_amplitude(spec),
                                      I_locked=spec.rated.I_rms * math.sqrt(2.0))
    ident = EquivalentCircuitIdentification(P.p, config)
    dt = ident.dt
    motor = InductionMotor(P)
    inverter = ThreePhaseInverter(spec.converter, overmodulation=True)
    dv = inverter.dv_error
    rng = np.random.default_rng(seed)
    sensors = spec.sensors if noise else spec.sensors.replace(current_noise=0.0, adc_bits=31,
                                                               adc_range=1e3)
    adcs = [CurrentADC(sensors, rng) for _ in range(3)]
    encoder = IncrementalEncoder(spec.sensors if noise else spec.sensors.replace(encoder_cpr=2 ** 40), dt)
    ns = default_substeps(P, dt)
    v_meas = (0.0, 0.0, 0.0)
    for _ in range(10 ** 7):
        if ident.done:
            return ident.result()
        isa, isb, _, _ = motor.currents()
        i_true = inverse_clarke(isa, isb)
        i_meas = tuple(a.sample(x) for a, x in zip(adcs, i_true))
        theta, _ = encoder.sample(motor.theta_m)
        v_ref = ident.step(i_meas, v_meas, theta)
        v_cmd = v_ref
        if compensate and dv:
            v_cmd = tuple(v + d for v, d in zip(v_ref, dead_time_compensation(i_meas, dv)))
        va, vb = inverter.applied_vector(v_cmd, i_true)
        v_meas = inverse_clarke(va, vb) if voltage == "applied" else tuple(v_ref)
        motor.advance(dt, va, vb, 0.0, substeps=ns)
    raise ParameterError("run_identification: the sequence did not finish")


def _adcs(spec: MachineSpec, seed: int) -> list:
    rng = np.random.default_rng(seed)
    return [CurrentADC(spec.sensors, rng) for _ in range(3)]


def run_identification_on_plant(spec: MachineSpec, config: IdentificationConfig,
                                 deep_bar: bool = True, thermal: bool = False,
                                 seed: int = 0) -> IdentificationResult:
    """The same sequence against the rig's whole IM plant
    (:class:`drive_plant.im_plant.IMDrivePlant`: inverter, deep-bar rotor, thermal network,
    load machine, ADCs, encoder), through its :meth:`~IMDrivePlant.measure` and
    :meth:`~IMDrivePlant.step` as the plant node would serve them."""
    from drive_plant.im_plant import IMDrivePlant

    ident = EquivalentCircuitIdentification(spec.parameters.p, config)
    plant = IMDrivePlant(spec, ident.dt, seed=seed, thermal=thermal, deep_bar=deep_bar)
    for _ in range(10 ** 7):
        if ident.done:
            return ident.result()
        m = plant.measure()
        plant.step(ident.step(m.i_abc, m.v_abc, m.theta_m), 0.0)
    raise ParameterError("run_identification_on_plant: the sequence did not finish")


# --------------------------------------------------------------------------------- V/f
def vf_config(spec: MachineSpec, case: str, Rs: float | None = None) -> VfConfig:
    """The V/f settings of a named case: ``"plain"`` (no boost), ``"boost"`` (automatic IR
    boost, dead time uncompensated), ``"boost+dtc"`` (boost and dead-time feed-forward)."""
    V_n = rated_phase_amplitude(spec)
    Rs = spec.parameters.Rs if Rs is None else Rs
    if case == "plain":
        return VfConfig(V_n=V_n, f_n=50.0)
    if case == "boost":
        return VfConfig(V_n=V_n, f_n=50.0, boost="ir", Rs=Rs)
    if case == "boost+dtc":
        return VfConfig(V_n=V_n, f_n=50.0, boost="ir", Rs=Rs, dead_time_compensation=True,
                        dv_error=dead_time_voltage_error(spec.converter))
    raise ParameterError(f"vf_config: unknown case {case!r} (plain, boost, boost+dtc)")


def vf_torque_sweep(spec: MachineSpec, config: VfConfig, speeds_rpm, f_slip: float,
                    dt: float = 2e-4, t_first: float = 2.0, t_point: float = 1.0,
                    t_record: float = 0.2, seed: int = 0) -> np.ndarray:
    """Mean electromagnetic torque [N m] of V/f operation at each held speed (Fig. 9-9).

    The load machine holds the shaft at each speed of ``speeds_rpm`` in turn (a huge inertia);
    the V/f controller runs at the stator frequency ``p omega_m + 2 pi f_slip``. The motor's
    state carries over from point to point; the torque is averaged over the last
    ``t_record`` of each point. The controller sees the currents through the machine file's
    ADCs (noise, quantisation).
    """
    P = spec.parameters.replace(J=1.0e6, T_coulomb=0.0, T_static=0.0)
    adcs = _adcs(spec, seed)
    ctl = VfController(config, dt)
    speeds = np.asarray(speeds_rpm, dtype=float)
    motor = InductionMotor(P, omega_m=speeds[0] * math.pi / 30.0)
    inverter = ThreePhaseInverter(spec.converter, overmodulation=True)
    ns = default_substeps(P, dt)
    out = np.empty(speeds.size)
    n_rec = max(1, round(t_record / dt))
    for j, n_rpm in enumerate(speeds):
        w_m = n_rpm * math.pi / 30.0
        motor.set_state((motor.psi_sa, motor.psi_sb), (motor.psi_ra, motor.psi_rb), w_m, motor.theta_m)
        w_s = P.p * w_m + 2.0 * math.pi * f_slip
        n = max(n_rec, round((t_first if j == 0 else t_point) / dt))
        acc = 0.0
        for k in range(n):
            isa, isb, _, _ = motor.currents()
            i = inverse_clarke(isa, isb)
            i_meas = tuple(a.sample(x) for a, x in zip(adcs, i))
            va, vb = inverter.applied_vector(ctl.step(w_s, i_meas), i)
            motor.advance(dt, va, vb, 0.0, substeps=ns)
            if k >= n - n_rec:
                acc += motor.electromagnetic_torque()
        out[j] = acc / n_rec
    return out


# ------------------------------------------------------------------------- slip frequency
def slip_drive_speeds(spec: MachineSpec, speed_rpm: float, loads, Rr_factor: float = 1.0,
                      dt: float = 2e-4, t_start: float = 1.5, t_load: float = 1.2,
                      t_record: float = 0.2, substeps: int | None = None, seed: int = 0):
    """Steady speeds of the slip-frequency sensorless drive under load steps (Fig. 9-16).

    The drive (nominal model = the machine file, IR boost, dead-time feed-forward) starts
    the motor to ``speed_rpm``; the load machine then applies each torque of ``loads`` [N m]
    in turn. The plant's rotor resistance is ``Rr_factor`` times the drive's (1.3: the
    "detuned" case of a rotor 30 % hotter than the model). Currents through the machine
    file's ADCs; the voltage is the inverter's average (the rig's ``phase_voltages``).

    Returns
    -------
    (numpy.ndarray, numpy.ndarray, numpy.ndarray)
        True mean speed [rad/s], the drive's estimate (9.25) [rad/s] and the mean
        electromagnetic torque [N m], one per load.
    """
    P = spec.parameters
    adcs = _adcs(spec, seed)
    drive = SlipFrequencySensorlessDrive(P, vf_config(spec, "boost+dtc"), dt)
    motor = InductionMotor(P)
    inverter = ThreePhaseInverter(spec.converter, overmodulation=True)
    ns = default_substeps(P, dt) if substeps is None else substeps
    Rr = Rr_factor * P.Rr
    w_ref = speed_rpm * math.pi / 30.0
    v_app = (0.0, 0.0, 0.0)
    n_rec = max(1, round(t_record / dt))
    rows = []
    for j, T_L in enumerate([None, *loads]):
        n = max(n_rec, round((t_start if T_L is None else t_load) / dt))
        acc = np.zeros(3)
        for k in range(n):
            isa, isb, _, _ = motor.currents()
            i = inverse_clarke(isa, isb)
            i_meas = tuple(a.sample(x) for a, x in zip(adcs, i))
            va, vb = inverter.applied_vector(drive.step(w_ref, i_meas, v_app), i)
            v_app = inverse_clarke(va, vb)
            motor.advance(dt, va, vb, 0.0 if T_L is None else T_L, Rr=Rr, substeps=ns)
            if k >= n - n_rec:
                acc += (motor.omega_m, drive.estimator.omega_m, motor.electromagnetic_torque())
        if T_L is not None:
            rows.append(acc / n_rec)
    a = np.asarray(rows)
    return a[:, 0], a[:, 1], a[:, 2]


# ------------------------------------------------------------------------------- figures
def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def write_identification(out_dir: Path, repeats: int = 120) -> tuple[Path, Path]:
    """Parameter errors of the identification against the machine file, three voltage sources."""
    plt = _plt()
    spec = rig_spec()
    P = spec.parameters
    cfg = IdentificationConfig(V_noload=rated_phase_amplitude(spec),
                               I_locked=spec.rated.I_rms * math.sqrt(2.0), repeats=repeats)
    cases = (("applied average voltage (the rig's phase_voltages)", dict(voltage="applied")),
             ("reference voltage, dead time uncompensated", dict(voltage="reference")),
             ("reference voltage, dead-time feed-forward", dict(voltage="reference", compensate=True)))
    results = [(label, run_identification(spec, cfg, **kw)) for label, kw in cases]
    # the same sequence on the whole plant (deep-bar rotor on), locked rotor at 50 Hz and 5 Hz
    plant = [(f"whole IM plant, deep bar on, locked rotor at {fl:g} Hz",
              run_identification_on_plant(spec, dataclasses.replace(cfg, f_locked=fl)))
             for fl in (50.0, 5.0)]
    keys = ("Rs", "Rr", "Lls", "Llr", "Lm")
    fig, (ax, bx) = plt.subplots(1, 2, figsize=(11, 4.2))
    x = np.arange(len(keys))
    for j, (label, r) in enumerate(results):
        e = r.circuit.errors(P)
        bars = ax.bar(x + (j - 1) * 0.27, [100 * e[k] for k in keys], 0.27, label=label)
        ax.bar_label(bars, fmt="%+.2f", fontsize=6, rotation=90, padding=2)
    ax.set_xticks(x, ["R_s", "R_r", "L_ls", "L_lr", "L_m"])
    ax.set_yscale("symlog", linthresh=0.1)
    ax.set_ylim(-5, 3000)
    ax.set_ylabel("error against the machine file [%] (symlog)")
    ax.axhline(0, color="k", lw=0.5)
    ax.grid(True, axis="y", alpha=0.3)
    ax.legend(fontsize=7, loc="upper left")
    ax.set_title(f"identified T circuit ({repeats} x {cfg.n_per_period} samples, "
                 f"dead time {1e6 * spec.converter.dead_time:g} us)", fontsize=9)
    r0 = results[0][1]
    bx.plot(r0.Z_lr_periods.real, r0.Z_lr_periods.imag, ".", ms=3, label="locked rotor, each period")
    bx.plot(r0.Z_lr.real, r0.Z_lr.imag, "k+", ms=12, label="mean")
    bx.set_xlabel("R [ohm]")
    bx.set_ylabel("X [ohm]")
    bx.ticklabel_format(useOffset=False)
    bx.set_title("locked-rotor impedance per period (applied voltage)", fontsize=9)
    bx.grid(True, alpha=0.3)
    bx.legend(fontsize=7)
    fig.tight_layout()
    out_dir.mkdir(parents=True, exist_ok=True)
    png = out_dir / "im_ident_errors.png"
    fig.savefig(png, dpi=90)
    plt.close(fig)
    lines = [f"Identification of `{spec.name}` (seed 001 Fig. 9-8): {repeats} periods of "
             f"{cfg.n_per_period} samples at {cfg.f_test:g} Hz per AC test, current ADC "
             f"{spec.sensors.adc_bits} bit with {1e3 * spec.sensors.current_noise:g} mA noise, "
             f"encoder {spec.sensors.encoder_cpr} counts, inverter dead time "
             f"{1e6 * spec.converter.dead_time:g} us + {spec.converter.V_device:g} V device drop.", "",
             "| voltage used | method | " + " | ".join(keys) + " | R_dc [ohm] | slip_nl | rotor moved |",
             "|---|---|" + "---|" * (len(keys) + 3)]
    lines.append("| (machine file) | truth | " + " | ".join(f"{getattr(P, k):.5g}" for k in keys)
                 + " | | | |")
    for label, r in results + plant:
        for name, c in (("exact inversion", r.circuit), ("classical approximation", r.classical)):
            e = c.errors(P)
            lines.append(f"| {label} | {name} | "
                         + " | ".join(f"{getattr(c, k):.5g} ({100 * e[k]:+.2f} %)" for k in keys)
                         + f" | {r.R_dc:.4f} | {r.slip_nl:.2e} | {r.omega_m_lr_max:.3g} rad/s |")
    md = out_dir / "im_ident_errors.md"
    md.write_text("\n".join(lines) + "\n")
    return png, md


VF_CASES = (("plain", "V/f, no boost"), ("boost", "automatic IR boost, dead time uncompensated"),
            ("boost+dtc", "IR boost + dead-time feed-forward"))


def write_vf(out_dir: Path) -> tuple[Path, Path]:
    """Torque against speed with the inverter dead time on, before and after compensation (Fig. 9-9)."""
    plt = _plt()
    spec = rig_spec()
    speeds = np.array([15, 30, 60, 100, 150, 200, 300, 450, 600, 900, 1200, 1500], dtype=float)
    slips = (0.5, 1.0, 2.0)
    ideal = rig_spec(dead_time=0.0, V_device=0.0)
    # reference: constant stator flux without dead time, at 600 r/min (below the voltage limit)
    ref = {fs: float(vf_torque_sweep(ideal, vf_config(ideal, "boost"), [600.0], fs)[0]) for fs in slips}
    data = {(case, fs): vf_torque_sweep(spec, vf_config(spec, case), speeds, fs)
            for case, _ in VF_CASES for fs in slips}
    fig, (ax, bx) = plt.subplots(1, 2, figsize=(11, 4.2))
    for case, label in VF_CASES:
        ax.plot(speeds, data[(case, 2.0)], "o-", ms=4, label=label)
    ax.axhline(ref[2.0], color="k", ls="--", lw=0.8, label="constant stator flux (no dead time)")
    ax.set_title("slip frequency 2 Hz, dead time on")
    for fs in slips:
        line, = bx.plot(speeds, data[("boost+dtc", fs)], "o-", ms=4, label=f"{fs:g} Hz, boost + dtc")
        bx.plot(speeds, data[("boost", fs)], "x:", color=line.get_color(), ms=5,
                label=f"{fs:g} Hz, boost only")
        bx.axhline(ref[fs], color=line.get_color(), ls="--", lw=0.8)
    bx.set_title("torque control characteristics (dashed: reference)")
    for a in (ax, bx):
        a.set_xlabel("speed [r/min]")
        a.set_ylabel("electromagnetic torque [N m]")
        a.grid(True, alpha=0.3)
        a.legend(fontsize=7)
    fig.suptitle(f"V/f operation of {spec.name}: dead time {1e6 * spec.converter.dead_time:g} us "
                 f"(per-leg error {dead_time_voltage_error(spec.converter):.1f} V), seed 001 Fig. 9-9")
    fig.tight_layout()
    out_dir.mkdir(parents=True, exist_ok=True)
    png = out_dir / "im_vf_torque_speed.png"
    fig.savefig(png, dpi=90)
    plt.close(fig)
    lines = [f"Torque [N m] of V/f operation at a held speed, slip frequency 2 Hz, dead time "
             f"{1e6 * spec.converter.dead_time:g} us + {spec.converter.V_device:g} V; reference "
             f"(constant stator flux, no dead time) {ref[2.0]:.2f} N m.", "",
             "| speed [r/min] | " + " | ".join(label for _, label in VF_CASES) + " |",
             "|---|" + "---|" * len(VF_CASES)]
    for j, n in enumerate(speeds):
        lines.append(f"| {n:g} | " + " | ".join(f"{data[(c, 2.0)][j]:.2f}" for c, _ in VF_CASES) + " |")
    md = out_dir / "im_vf_torque_speed.md"
    md.write_text("\n".join(lines) + "\n")
    return png, md


def write_slip(out_dir: Path) -> tuple[Path, Path]:
    """Speed-accuracy characteristics of the slip-frequency sensorless drive, tuned and detuned."""
    plt = _plt()
    spec = rig_spec()
    speeds = (60.0, 300.0, 750.0, 1200.0, 1500.0)
    loads = (0.0, 2.0, 4.0, 6.7)
    res = {(rf, n): slip_drive_speeds(spec, n, loads, Rr_factor=rf) for rf in (1.0, 1.3) for n in speeds}
    fig, (ax, bx) = plt.subplots(1, 2, figsize=(11, 4.2))
    w_rated = 1500.0 * math.pi / 30.0
    for rf, mk in ((1.0, "o-"), (1.3, "x--")):
        for j, n in enumerate(speeds):
            w, _, _ = res[(rf, n)]
            ax.plot(loads, w * 30.0 / math.pi, mk, ms=4, color=f"C{j}",
                    label=f"{n:g} r/min" if rf == 1.0 else None)
            bx.plot(loads, 100.0 * (w - n * math.pi / 30.0) / w_rated, mk, ms=4, color=f"C{j}",
                    label=f"{n:g} r/min, {'tuned' if rf == 1.0 else 'Rr +30 %'}")
    ax.set_ylabel("speed [r/min]")
    ax.set_title("speed against load (o tuned, x true Rr 30 % above the model's)")
    bx.set_ylabel("speed error [% of 1500 r/min]")
    bx.set_title("speed accuracy")
    for a in (ax, bx):
        a.set_xlabel("load torque [N m]")
        a.grid(True, alpha=0.3)
        a.legend(fontsize=6, ncol=2)
    fig.suptitle("slip-frequency sensorless control (9.24)-(9.25), IR boost + dead-time "
                 "compensation, seed 001 Fig. 9-16")
    fig.tight_layout()
    out_dir.mkdir(parents=True, exist_ok=True)
    png = out_dir / "im_slip_speed_accuracy.png"
    fig.savefig(png, dpi=90)
    plt.close(fig)
    lines = ["Speed error of the slip-frequency sensorless drive [% of 1500 r/min], steady state "
             "under each load; tuned / true Rr 30 % above the drive's.", "",
             "| command [r/min] | " + " | ".join(f"{T:g} N m" for T in loads) + " |",
             "|---|" + "---|" * len(loads)]
    for n in speeds:
        cells = []
        for j in range(len(loads)):
            e = [100.0 * (res[(rf, n)][0][j] - n * math.pi / 30.0) / w_rated for rf in (1.0, 1.3)]
            cells.append(f"{e[0]:+.3f} / {e[1]:+.2f}")
        lines.append(f"| {n:g} | " + " | ".join(cells) + " |")
    md = out_dir / "im_slip_speed_accuracy.md"
    md.write_text("\n".join(lines) + "\n")
    return png, md


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=Path("docs/figures"))
    ap.add_argument("--only", choices=("ident", "vf", "slip"), action="append")
    args = ap.parse_args(argv)
    which = args.only or ["ident", "vf", "slip"]
    writers = {"ident": write_identification, "vf": write_vf, "slip": write_slip}
    for w in which:
        png, md = writers[w](args.out)
        print(f"figure: {png}\ntable:  {md}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
