# The paper's velocity study (Dorival, Metrikine & Simone, OMAE 2008, section 4,
# Tables 1 and 2), repeated over many random sheets: `snakemake -j2`.
# Every key is written out with its default from the schema
# (src/icelattice/data/config.schema.yaml, linked as workflow/schemas/); a file of
# your own needs only the keys it changes. Units are SI, as the names say.

study:
  seed: 2008                     # realisation seeds: SeedSequence((seed, velocity index, realisation index))
  velocities_m_s: [0.1, 0.2, 0.3, 0.4, 0.5]
  realisations: 30               # random sheets per velocity
  batch_size: 15                 # realisations per workflow job (sample and simulate): 2 jobs per velocity
  history_grid_s: 0.05           # time grid of the force-history bands, s
  psd_segment_s: 2.0             # Welch segment of the contact-force spectra, s (resolution 0.5 Hz)
  runtime_min_per_realisation: 10   # scheduler estimate; a simulate job asks for 5 + count x this, min
  target_ci_halfwidth_N: null    # adaptive precision: add batches until the 95 % CI half-width of the mean peak force is below this, N
  max_realisations: null         # adaptive precision: at most this many per velocity (required with a target)

sheet:
  length_m: 70.0                 # along the push direction x
  width_m: 40.0                  # along the structure, y
  spacing_m: 1.0                 # mean spring length h
  thickness_m: 1.0
  perturbation: 0.2              # node perturbation radius, fraction of h
  orientation: "y"               # y: node columns parallel to the wall (flat faces); x: zig-zag faces
  flat_faces: true               # keep the pushed face and the face meeting the structure flat

material:
  youngs_modulus_Pa: 1.0e+7
  calibration: paper             # paper: eq. 3 as printed (the modulus is C11); youngs: true plane-strain E
  density_kg_m3: 920.0
  damping_ratio: 0.01            # of each element's two-mass oscillator
  critical_strain: 0.01          # dl_lim / l0 of a normal element
  weak_fraction: 0.1
  weak_factor: 0.1               # dl_lim reduction of weak elements
  weak_cluster_radius_m: 5.0     # weak elements drawn as clusters of this radius (0: independent)
  cov_stiffness: 0.1             # coefficients of variation of the Gaussian k, c, dl_lim
  cov_damping: 0.1
  cov_strength: 0.1

contact:
  mu_structure: 0.02             # ice-structure Coulomb friction
  mu_ice: 0.1                    # ice-ice (crack lips)
  lip_distance_factor: 0.99      # lips touch at f x h (never joined) or f x min(l0, length at break)
  lip_stiffness_factor: 1.0      # lip spring stiffness / regular element stiffness
  search_skin_factor: 0.3        # Verlet skin, fraction of h

structure:
  kind: wall                     # wall | indenter | inclined
  width_m: null                  # indenter: width of its flat face
  center_y_m: null               # indenter/inclined: y of the centre (default: sheet centre)
  angle_deg: 0.0                 # inclined: angle from the y axis

loading:
  displacement_m: 2.5            # stop when the pushed edge has moved this far
  end_time_s: null               # or stop at this time instead
  gap_m: 0.0                     # initial gap between the face and the structure
  initial_motion: edge           # edge: sheet at rest, left edge starts moving; sheet: whole sheet drifts

solver:
  integrator: hht                # hht (one solve per step, the paper's) | hht-newton | explicit
  alpha: 0.1                     # HHT alpha in [0, 1/3]
  dt_factor: 0.1                 # dt = dt_factor x T_crit, T_crit = h sqrt(rho/E)
  record_every: 10               # history row every this many steps
  cg_tol: 1.0e-6
  cg_max_iter: 500
  newton_tol: 1.0e-8
  newton_max_iter: 20
  energy_tolerance: 0.05         # diverged when the energy residual (energy created) exceeds this fraction of the energy put in
  n_snapshots: 6                 # crack-pattern snapshots per run (plus the peak)
  max_steps: 100000000           # pre-flight: refuse a run of more time steps (~4,000 x the paper's longest run)
