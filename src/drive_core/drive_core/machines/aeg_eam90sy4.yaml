# AEG eAM 90SY 4Ex class squirrel-cage induction motor (seed 000's test-bench machine):
# 1 kW, 4 poles (p = 2), 400 V star 50 Hz, nameplate ~2.5 A, ~1420 r/min, ~6.7 N m.
# The seed gives no circuit parameters; this set is chosen so that the rated point is
# consistent (derivation in docs/induction_machine.md, checked by
# tests/unit/test_induction_motor.py::test_rated_point_consistent):
#
#   per-phase T circuit, 50 Hz: Xls = Xlr = 2 pi 50 * 0.025 = 7.85 ohm, Xm = 131.9 ohm
#   Rs, Rr are the cold values at T_ref = 20 degC (DC rotor resistance; the deep-bar model
#   adds the slip-frequency rise). The rated point is the hot one: solving the T circuit at
#   V = 230.9 V, slip s = (1500 - 1420)/1500 = 0.0533 together with the thermal network's
#   steady state (drive_core.im_params.ThermalParams defaults) gives
#     theta_s = 94 degC (Rs = 9.68 ohm, copper), theta_r = 101 degC (Rr = 5.99 ohm at
#     f_r = 2.67 Hz, aluminium + deep bar),
#     I_s = 2.42 A rms, cos phi = 0.74, T_e = 6.82 N m, shaft T = 6.70 N m (friction
#     B w + T_c = 0.119 N m), P_out = 996 W, losses Cu_s 171 W + Cu_r 57 W + Fe 46 W +
#     friction 18 W, efficiency 0.774.
#   Rr = 4.5128 ohm is the value that makes the shaft torque exactly 6.70 N m there;
#   Rs = 7.5 ohm, Lm = 0.42 H and Lls = Llr = 0.025 H give the nameplate current and
#   power factor class (I 2.4-2.5 A, cos phi 0.74-0.78, eta 0.76-0.78 for 1 kW, 4 poles).
#   Hot: breakdown torque 17.0 N m (2.5 x rated) at s = 0.34, starting torque 12.7 N m
#   (1.9 x, deep bar included), starting current 10.5 A rms (4.2 x rated).
# Mechanics: J = motor rotor 0.0025 + dynamo and coupling 0.0055 kg m^2; friction of
# motor + dynamo (bearings, brushes): viscous 4e-4 N m s/rad, Coulomb 0.06 N m,
# breakaway (static, seed 000 Fig. 1) 0.15 N m.
machine: induction
name: aeg_eam90sy4
description: AEG eAM 90SY 4Ex-class 1 kW 4-pole cage motor (seed 000), consistent rated point
parameters:
  Rs: 7.5
  Rr: 4.5128
  Lls: 0.025
  Llr: 0.025
  Lm: 0.42
  p: 2
  J: 0.008
  B: 4.0e-4
  T_coulomb: 0.06
  T_static: 0.15
  T_ref: 20.0
rated:
  T: 6.7          # N m, shaft
  I: 2.5          # A rms per phase (nameplate; the model gives 2.42 A hot)
  I_rms: 2.5      # the same, stated as rms for the protection (amplitude 3.54 A)
  V: 400.0        # V rms line to line (star: 230.9 V phase)
  omega: 148.7021 # rad/s = 1420 r/min
converter:
  # Three-phase diode bridge on the 400 V mains with a DC-link capacitor (the VSI's): the
  # capacitor charges to the line-to-line peak sqrt(2) x 400 = 565.7 V (1.35 x 400 = 540 V is
  # the mean of a bridge feeding a continuous inductive current, not a capacitor link), less
  # two diode drops (1.6 V) and half the six-pulse ripple at the rated input (1.3 kW, 2.3 A
  # on 470 uF: I/(6 f C) = 16 V p-p, -8 V): 556 V. Its linear range V_dc/sqrt(3) = 321 V
  # is 1.7 % below the motor's rated phase peak 326.6 V, so the inverter uses SVPWM with
  # overmodulation (hexagon, line-to-line voltages up to V_dc; docs/induction_machine.md).
  V_dc: 556.0
  f_pwm: 10000.0
sensors:
  encoder_cpr: 1024   # seed 000: 1024-line encoder (counts as the issue states)
  adc_bits: 16        # seed 000: 16-bit A/D
  adc_range: 20.0
  current_noise: 0.005
  speed_window: 0.02  # verification speed: 1024 counts over 20 ms = 0.31 rad/s resolution (seed 000: "variable integration step")
load:
  tau: 0.005          # dynamo on a resistor bank, armature lag
  T_max: 15.0
