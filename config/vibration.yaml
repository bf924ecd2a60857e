# Ice-induced vibration of a spring-mounted structure: `snakemake -j2 --configfile config/vibration.yaml`.
# The physics is the main config's (config/config.yaml, the paper scene: 70 m x 40 m sheet of
# 1 m thick ice, h = 1 m, pushed against a plane wall), with the wall on a spring mount; the
# default target then also runs the vibration analysis (icelattice.vibration, README
# "Ice-induced vibration"): results/vibration/*.parquet, results/plots/vibration_*.png.
#
# The structure (README, "Ice-induced vibration"): its natural frequency sits where the ice
# failure frequency of the rigid-wall study crosses it. Measured on the default study
# (30 sheets per velocity, pushed 2.5 m; icelattice.vibration.failure_frequency: the inverse
# of the mean time between the force maxima that start drops of >= 10 % of the peak force):
# median 0.83, 1.45, 1.94, 2.30, 2.56 Hz at 0.1, 0.2, 0.3, 0.4, 0.5 m/s (f = v / L_c with
# L_c = 0.175 m), and 0.63-0.69 Hz at 0.05 m/s, 0.13 Hz at 0.03 m/s (one to two sheets).
# f_n = 1.5 Hz is crossed at about 0.2 m/s, the middle of the sweep.
# The model is 2D per unit thickness: mass_kg is per metre of ice thickness, i.e. the modal
# mass of the structure for the scene's 1 m thick ice. 1.0e6 kg is the order of a compliant
# bottom-founded offshore structure's first-mode modal mass; with it k = m (2 pi f_n)^2 =
# 8.883e7 N/m, a static deflection of 2.3 cm under the scene's ~2 MN peak force, and a
# lock-in amplitude (peak structure velocity 1.2 v) of 1.2 v / (2 pi f_n) = 2.5 cm at
# 0.2 m/s. Damping ratio 2 %, within the 1-5 % of offshore structures.
#
# Velocities: the paper's 0.1-0.5 m/s, extended down to 0.03 m/s, where the rigid wall's
# failure frequency (0.13 Hz) is a tenth of f_n: intermittent crushing, if the model shows
# it, lives there; 0.3-0.5 m/s fail faster than f_n (continuous crushing); 0.15 and 0.2 m/s
# bracket the crossing. Below 0.03 m/s a 2.5 m push costs more than the study can afford
# (0.02 m/s: 125 s, 130,000 steps a run). Every run is the paper's push of 2.5 m, the records
# the failure frequency was measured on (4.3 s of contact at 0.5 m/s to 82 s at 0.03 m/s;
# Welch segments of 4 s, 0.25 Hz resolution).
#
# Sizing (45 min with -j2 on this machine, 2 shared cores):
#   measured 2026-12-16 with the machine loaded by the lead's study and other helpers (load
#   ~5): two spring-mounted paper-scene runs side by side (as -j2 runs them), 10,426 steps
#   each in 21.1 and 22.4 s of stepping: ~2.1 ms/step each, 1.05 ms/step for the pair
#   (alone: 0.85-0.95 ms/step; spring / rigid per step 0.99, min of 2 interleaved runs each).
#   A sheet at all 8 velocities: 2.5 m / v summed = 207 s simulated = 216,000 steps of
#   dt = 0.96 ms; x 8 sheets = 1.73 million steps x 1.05 ms = 1,820 s = 30 min; sampling,
#   numba cache, 16 + 16 job start-ups (~5 s each), aggregate, plots, spectra, vibration
#   ~4 min. Total ~34 min; the longest job (4 runs at 0.03 m/s, ~12 min) starts first.
#   On a quiet machine about half.

study:
  velocities_m_s: [0.03, 0.05, 0.1, 0.15, 0.2, 0.3, 0.4, 0.5]
  realisations: 8                # sheets per velocity
  batch_size: 4                  # 2 simulate jobs per velocity
  psd_segment_s: 4.0             # the study's force spectra (rule spectra) with the vibration PSDs' segment
  runtime_min_per_realisation: 5

structure:
  kind: wall
  mount: spring
  mass_kg: 1.0e+6                # per metre of ice thickness (the model is 2D per unit thickness)
  stiffness_N_m: 8.883e+7        # f_n = sqrt(k/m) / (2 pi) = 1.500 Hz
  damping_ratio: 0.02

loading:
  displacement_m: 2.5            # the paper's push (the main config's), at every velocity

vibration:
  drop_fraction: 0.1             # a load drop: >= 10 % of the run's peak force (~0.2 MN)
  segment_s: 4.0                 # Welch segment of the force/displacement PSDs, s (0.25 Hz)
  lockin_frequency_band: 0.2     # lock-in: displacement within 20 % of f_n, force within 20 % of it
  lockin_velocity_ratio: [1.0, 1.5]   # lock-in: peak structure velocity / ice velocity (Toyama ~1.2)
  intermittent_frequency_ratio_max: 0.5   # intermittent: failure frequency <= f_n / 2
  intermittent_correlation_min: 0.7       # intermittent: displacement follows the force
  min_drops: 2                   # intermittent: a sawtooth of at least 2 load drops
