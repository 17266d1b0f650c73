# Surface-mounted PMAC motor of Grcar, Cafuta, Stumberger, Stankovic, "Pulsating torque
# reduction for permanent magnet AC motors", IEEE CCA 2001 (seed 003), Appendix B, Table I.
# Contract keys only (the loader refuses others); the flux harmonics, cogging and thermal
# model are in drive_core.pmsm_params.GRCAR_PMAC_EXTRAS (docs/pmsm.md).
#   paper:    R = 0.34 ohm, L = 2 mH (Ld = Lq: "only symmetrical machines are considered"),
#             Psi0 = 0.0957 Vs (amplitude-invariant dq), J = 0.0016 kg m^2 (drive inertia:
#             PMAC + coupled DC load machine), te = 9.5 N m, p = 4 pole pairs, Ns = 24.
#   assumed:  B = 1e-4 N m s/rad (contract example; "B small"), T_coulomb = 0.02 N m
#             (0.2 % of rated torque); resistance at 20 degC.
#   derived:  rated current from te = 3/2 p psi_pm iq:
#               I = 9.5 / (1.5 * 4 * 0.0957) = 16.545 A (peak phase current = |i_dq|)
#             rated speed assumed 3000 r/min = 314.159 rad/s; at rated torque the voltage
#             |u_dq| = |(R I + we psi, we L I)| = |(5.6 + 120.3, 41.6)| = 132.6 V fits the
#             300 V link (linear SVPWM limit V_dc/sqrt(3) = 173.2 V).
#   sensors:  4096 counts/rev encoder; ADC full scale 40 A (2.4 x rated, for overload).
#   load:     torque-controlled DC machine (the paper's PMAC-DC rig), 15 N m limit.
machine: pmsm
name: grcar_pmac
description: Grcar et al. 2001 surface PMAC motor (Table I), p = 4, Ns = 24
parameters:
  R: 0.34
  Ld: 0.002
  Lq: 0.002
  psi_pm: 0.0957
  p: 4
  J: 0.0016
  B: 1.0e-4
  Ns: 24
  T_coulomb: 0.02
rated:
  T: 9.5
  I: 16.545
  I_peak: 16.545  # = |i_q| at rated torque (amplitude-invariant dq)
  omega: 314.159
converter:
  V_dc: 300.0
  f_pwm: 10000.0
sensors:
  encoder_cpr: 4096
  adc_bits: 12
  adc_range: 40.0
  current_noise: 0.01
  speed_window: 0.001
load:
  tau: 0.001
  T_max: 15.0
