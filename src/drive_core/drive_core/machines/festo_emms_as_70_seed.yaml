# FESTO EMMS-AS-70-MK-LS-RRB with the seed's literal datasheet values (seed 002, Table 1).
# Not self-consistent: Kt/Ke = sqrt(3); at 360 V the model's no-load speed is
# 360 * Kt / (B R + Ke Kt) = 666.7 rad/s (6366 r/min), not the stated 4100 r/min.
# Kept so that the seed's own transfer function (eq. (3)) and claims can be checked.
machine: dc
name: festo_emms_as_70_seed
description: FESTO EMMS-AS-70 DC servo, seed 002 literal values (inconsistent)
parameters:
  R: 6.71
  L: 0.01344
  Ke: 0.4986
  Kt: 0.864
  J: 6.9e-5
  B: 0.00533
rated:
  T: 2.29
  I: 2.650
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
