# FreePistonStart plant: the UTP 5-kW free-piston linear engine-generator of the seed paper
# (Zulkifli, Karsiti, Aziz, IEEE VPPC 2008), during starting (no combustion).
#
# Every parameter: value in engineers' units, its unit, the valid range (inclusive), its source,
# and whether it is an estimate (not stated in the paper). The loader (lg_env/config.py) converts
# to SI; nothing here is changed silently: an override outside the range is an error.
#
# "fitted to Fig. N" means: chosen by `python -m lg_env.paper.calibrate` so that the model reproduces
# that figure of the paper; the fit and its result are in docs/plant/validation.md.
schema: freepiston-plant/1
parameters:
  # --- geometry -------------------------------------------------------------------------------
  bore:
    value: 76.0
    unit: mm
    range: [40.0, 150.0]
    source: "paper sec. II (piston diameter 76 mm)"
    estimate: false
  tdc_amplitude:
    value: 34.5
    unit: mm
    range: [20.0, 60.0]
    source: "paper sec. III-A, VI (69 mm total stroke TDC2-TDC1, 34.5 mm about the centre)"
    estimate: false
  clearance_length:
    value: 6.8
    unit: mm
    range: [1.0, 30.0]
    source: "estimate (shared/reference lumped model); checked against Fig. 9's ideal peak (16-17 bar at full stroke)"
    estimate: true
  head_gap:
    value: 4.0
    unit: mm
    range: [0.5, 29.0]
    source: "estimate: mechanical gap between piston crown and head at nominal TDC; the rest of the clearance volume is bowl and crevices"
    estimate: true
  exhaust_port_from_bdc:
    value: 24.0
    unit: mm
    range: [1.0, 60.0]
    source: "estimate (Yuan et al. 2018 via Raheem et al. 2022: 25 mm on a 90 mm stroke; shared/reference uses 24 mm)"
    estimate: true
  # --- mass -----------------------------------------------------------------------------------
  translator_mass:
    value: 4.523
    unit: kg
    range: [1.0, 20.0]
    source: "estimate, fitted to sec. V by python -m lg_env.paper.calibrate (mean cyclic frequency at full amplitude 25 Hz over the Fig. 13 forces); similar machines 4.8-7 kg"
    estimate: true
  # --- gas springs and blow-by ----------------------------------------------------------------
  polytropic_index:
    value: 1.38
    unit: "-"
    range: [1.05, 1.67]
    source: "paper footnote 3 (k = 1.38)"
    estimate: false
  flow_gamma:
    value: 1.4
    unit: "-"
    range: [1.05, 1.67]
    source: "literature: ratio of specific heats of air, used in the orifice-flow law"
    estimate: false
  ambient_pressure:
    value: 1.01325
    unit: bar
    range: [0.5, 1.5]
    source: "standard atmosphere"
    estimate: false
  ambient_temperature:
    value: 298.15
    unit: K
    range: [230.0, 330.0]
    source: "standard laboratory conditions"
    estimate: false
  gas_constant:
    value: 287.05
    unit: J/(kg K)
    range: [280.0, 295.0]
    source: "literature: specific gas constant of dry air"
    estimate: false
  leak_area:
    value: 2.165
    unit: mm^2
    range: [0.0, 50.0]
    source: "estimate, fitted to Fig. 9 by python -m lg_env.paper.calibrate (peak pressure 28 % below the leak-free ideal, cranked over the full stroke at 440 cycles/min)"
    estimate: true
  discharge_coefficient:
    value: 0.8
    unit: "-"
    range: [0.1, 1.0]
    source: "literature: ring-gap orifice (BIT, Neiranji Gongcheng 36(5) 2015); only Cd*leak_area matters"
    estimate: true
  # --- friction and cogging -------------------------------------------------------------------
  coulomb_friction:
    value: 159.4
    unit: N
    range: [0.0, 1000.0]
    source: "paper sec. IV-A: 200 N measured, 'adjusted in later stages'; fitted to Fig. 13 by python -m lg_env.paper.calibrate (280 N reaches 34.5 mm at 0.75 s, the middle of its 1.0-s plot) after leak_area (Fig. 9) and mass (sec. V)"
    estimate: true
  static_friction_ratio:
    value: 1.0
    unit: "-"
    range: [1.0, 2.0]
    source: "estimate: breakaway force / sliding force (the paper gives one fixed value)"
    estimate: true
  viscous_friction:
    value: 0.0
    unit: N s/m
    range: [0.0, 200.0]
    source: "paper sec. IV-A treats friction as speed-independent; 12 N s/m in Facheris (PoliMi 2021)"
    estimate: true
  cogging_peak:
    value: 300.0
    unit: N
    range: [0.0, 1000.0]
    source: "paper Fig. 8 (FEA, peak about +-300 N)"
    estimate: false
  cogging_period:
    value: 10.0
    unit: mm
    range: [1.0, 69.0]
    source: "estimate: Fig. 8's axis is unreadable in the text; one slot pitch, pole_pitch / 3"
    estimate: true
  # --- linear motor and drive -----------------------------------------------------------------
  force_constant:
    value: 24.2
    unit: N/A
    range: [1.0, 100.0]
    source: "paper sec. II (24.2 N/A maximum, six-step); back-EMF constant equal in SI (V s/m)"
    estimate: false
  pole_pitch:
    value: 30.0
    unit: mm
    range: [5.0, 100.0]
    source: "estimate: tubular PM machine of this size; sets commutation every pole_pitch / 3"
    estimate: true
  phase_resistance:
    value: 0.5
    unit: ohm
    range: [0.01, 10.0]
    source: "estimate, no published value for this machine: per-unit scaling, 0.02-0.2 pu of the 2.2 ohm phase base (75 V, 34 A) gives 0.05-0.45 ohm; 0.5 kept as a conservative upper value (1.16 kW six-step copper loss at 34 A); PoliMi 10-kW FPLG design: 0.16 ohm"
    estimate: true
  phase_inductance:
    value: 2.0
    unit: mH
    range: [0.05, 50.0]
    source: "estimate, no published value for this machine: 0.2-0.5 pu reactance at ~100 Hz (6 m/s, 30 mm pole pitch) gives 0.7-1.75 mH, iron-cored tubular machines higher; 2 kept (L/R = 4 ms; linear PM actuators 2-8 ms); sensitivity 0.5-4 mH in README"
    estimate: true
  current_limit:
    value: 34.0
    unit: A
    range: [1.0, 200.0]
    source: "paper sec. II (34 A maximum continuous coil rating)"
    estimate: false
  bus_voltage:
    value: 150.0
    unit: V
    range: [12.0, 600.0]
    source: "design choice: above the ~133 V line back-EMF at the ~5.5 m/s peak speed of a full start; on the per-phase drive the force at 34 A falls off above ~3 m/s (-53 % at 5 m/s) and ~220 V would hold it through the last stroke (README); the 60 V rig bus of Zainal Abidin et al. 2012 does not start this plant"
    estimate: true
  current_loop_time_constant:
    value: 0.5
    unit: ms
    range: [0.05, 5.0]
    source: "estimate: PWM current loop of about 300 Hz bandwidth with back-EMF feed-forward (a lab drive under a real-time controller)"
    estimate: true
  # --- numerics -------------------------------------------------------------------------------
  substep:
    value: 200.0
    unit: us
    range: [1.0, 500.0]
    source: "numerics: fixed RK4 step; convergence shown in tests/test_integrator.py"
    estimate: false
