# FESTO EMMS-AS-70-MK-LS-RRB as a DC servo (seed 002), physically consistent set.
# Derivation (docs/machines.md): the seed's Kt/Ke = 0.864/0.4986 = sqrt(3) (a line-line
# vs phase constant mix-up) and its constants do not give its own no-load speed.
#   Kt = Ke = k from the no-load voltage balance  V_r = R I_0 + k omega_0
#     k = (360 - 6.71 * 2.6) / (4100 * 2 pi / 60) = 0.797841 V s/rad = N m/A
#   friction at no load balances the no-load current  k I_0 = B omega_0 + T_coulomb
#     with T_coulomb = 0.1 N m (assumed, ~4 % of rated torque):  B = 0.0045985 N m s/rad
#   rated current from the rated torque  I_r = T_r / k = 2.870 A
# R, L and J are the seed's values.
machine: dc
name: festo_emms_as_70
description: FESTO EMMS-AS-70 DC servo, consistent set (Kt = Ke, matches no-load speed and current)
parameters:
  R: 6.71
  L: 0.01344
  Ke: 0.797841
  Kt: 0.797841
  J: 6.9e-5
  B: 0.0045985
  T_coulomb: 0.1
  T_static: 0.12
rated:
  T: 2.29
  I: 2.870
  V: 360.0
  omega: 429.351
converter:
  V_dc: 400.0
  f_pwm: 10000.0
sensors:
  encoder_cpr: 4096
  adc_bits: 12
  adc_range: 20.0
  current_noise: 0.01
  speed_window: 0.001
load:
  tau: 0.001
  T_max: 5.0
