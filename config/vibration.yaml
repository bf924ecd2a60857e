# Ice-induced vibration of a spring-mounted structure: `snakemake -j2 --configfile config/vibration.yaml`.
# The physics is the main config's (config/config.yaml, the paper scene: 70 m x 40 m sheet of
# 1 m thick ice, h = 1 m, pushed against a plane wall), with the wall on a spring mount; the
# default target then also runs the vibration analysis (icelattice.vibration, README
# "Ice-induced vibration"): results/vibration/*.parquet, results/plots/vibration_*.png.
#
# The structure (README, "Ice-induced vibration"): its natural frequency sits where the ice
# failure frequency of the rigid-wall study crosses it. Measured on the default study
# (30 sheets per velocity, pushed 2.5 m; icelattice.vibration.failure_frequency, drops of
# >= 10 % of the peak force): median 0.83, 1.45, 1.94, 2.30, 2.56 Hz at 0.1 ... 0.5 m/s, so
# f_n = 1.5 Hz is crossed at about 0.2 m/s, the middle of the sweep.
# The model is 2D per unit thickness: mass_kg is per metre of ice thickness, i.e. the modal
# mass of the structure for 1 m thick ice. 1.0e6 kg is the order of a compliant bottom-founded
# offshore structure's first-mode modal mass; with it k = m (2 pi f_n)^2 = 8.883e7 N/m, a
# static deflection of 2.3 cm under the scene's ~2 MN peak force, and a lock-in amplitude
# (peak structure velocity 1.2 v) of 1.2 v / (2 pi f_n) = 2.5 cm at 0.2 m/s.
# Damping ratio 2 %, within the 1-5 % of offshore structures.
#
# Velocities: the paper's 0.1-0.5 m/s, extended down to 0.02 m/s, where the failure frequency
# (~ v / 0.17 m on the rigid wall) is a tenth of f_n or less: intermittent crushing, if the
# model shows it, lives there; 0.3-0.5 m/s have failure frequencies above f_n (continuous
# crushing). Denser steps around the crossing.
# Every run lasts loading.end_time_s = 30 s (not a push distance): the same record length at
# every velocity (Welch segments of 8 s, 0.125 Hz resolution, 6 segments with half overlap),
# the same cost per run; the pushed edge moves 0.6 m at 0.02 m/s (the first load build-up of
# the rigid runs peaks after 0.3-0.7 m) and 15 m at 0.5 m/s.
#
# Sizing (45 min with -j2 on this machine, 2 shared cores = 5,400 job-seconds):
#   one 30 s spring-mounted paper-scene run = 31,278 steps at 0.85-0.95 ms/step measured
#   2026-12-16 with the machine loaded by the lead's study (load ~3.6): ~30 s per run
#   (spring / rigid per step 0.99, min of 2 interleaved 10 s runs each at 0.2 m/s).
#   10 velocities x 10 sheets = 100 runs -> 3,000 job-s; sampling, numba cache, aggregate,
#   plots, vibration analysis ~200 job-s; 20 simulate jobs of 5 runs (~150 s each) pack the
#   two cores evenly. Total ~3,200 job-s / 2 cores = 27 min; the margin to 45 min covers a
#   busier machine.

study:
  velocities_m_s: [0.02, 0.03, 0.05, 0.075, 0.1, 0.15, 0.2, 0.3, 0.4, 0.5]
  realisations: 10
  batch_size: 5
  psd_segment_s: 8.0             # the force spectra of the study (rule spectra) on the same records
  runtime_min_per_realisation: 2

structure:
  kind: wall
  mount: spring
  mass_kg: 1.0e+6                # per metre of ice thickness (the model is 2D per unit thickness)
  stiffness_N_m: 8.883e+7        # f_n = sqrt(k/m) / (2 pi) = 1.500 Hz
  damping_ratio: 0.02

loading:
  end_time_s: 30.0               # the same record at every velocity (see above)

vibration:
  drop_fraction: 0.1             # a load drop: >= 10 % of the run's peak force (~0.2 MN)
  segment_s: 8.0                 # Welch segment of the force/displacement PSDs, s
  lockin_frequency_band: 0.2     # lock-in: displacement within 20 % of f_n, force within 20 % of it
  lockin_velocity_ratio: [1.0, 1.5]   # lock-in: peak structure velocity / ice velocity (Toyama ~1.2)
  intermittent_frequency_ratio_max: 0.5   # intermittent: failure frequency <= f_n / 2
  intermittent_correlation_min: 0.7       # intermittent: displacement follows the force
  min_drops: 2                   # intermittent: a sawtooth of at least 2 load drops
