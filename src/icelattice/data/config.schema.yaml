# JSON schema (draft 2020-12, written as YAML) for an icelattice configuration.
# Every key has a default; the defaults are the paper's velocity study
# (Dorival, Metrikine & Simone, OMAE 2008, section 4, Table 1).
$schema: "https://json-schema.org/draft/2020-12/schema"
title: icelattice configuration
type: object
additionalProperties: false
default: {}
properties:
  study:
    type: object
    additionalProperties: false
    default: {}
    properties:
      seed: {type: integer, minimum: 0, default: 2008, description: "study seed; realisation seeds are SeedSequence((seed, velocity index, realisation index))"}
      velocities_m_s:
        type: array
        minItems: 1
        items: {type: number, exclusiveMinimum: 0, maximum: 50}
        default: [0.1, 0.2, 0.3, 0.4, 0.5]
        description: "ice velocities of the sweep, m/s"
      realisations: {type: integer, minimum: 1, maximum: 1000000, default: 30, description: "random sheets per velocity"}
      batch_size: {type: integer, minimum: 1, maximum: 100000, default: 15, description: "realisations run by one workflow job (15: a job of the paper study lasts 0.7-3.3 min, so its start-up, about 2.7 s, is 1-6 % of it)"}
      history_grid_s: {type: number, exclusiveMinimum: 0, default: 0.05, description: "time grid of the per-velocity force-history bands, s"}
      psd_segment_s: {type: number, exclusiveMinimum: 0, maximum: 100000, default: 2.0, description: "Welch segment of the contact-force spectra, s (frequency resolution 1/segment; cut to a record shorter than it)"}
      target_ci_halfwidth_N: {type: ["number", "null"], exclusiveMinimum: 0, default: null, description: "adaptive precision: after study.realisations sheets per velocity, add batches of study.batch_size until the 95 % confidence half-width of the mean peak force is below this, N (null: a fixed study.realisations)"}
      max_realisations: {type: ["integer", "null"], minimum: 1, maximum: 1000000, default: null, description: "adaptive precision: at most this many realisations per velocity (required with study.target_ci_halfwidth_N; at least study.realisations)"}
      runtime_min_per_realisation: {type: number, exclusiveMinimum: 0, maximum: 100000, default: 10, description: "workflow: scheduler runtime estimate per realisation, minutes (a simulate job asks for 5 + batch count x this)"}
  sheet:
    type: object
    additionalProperties: false
    default: {}
    properties:
      length_m: {type: number, exclusiveMinimum: 0, maximum: 100000, default: 70.0, description: "extent along the push direction x, m"}
      width_m: {type: number, exclusiveMinimum: 0, maximum: 100000, default: 40.0, description: "extent along the wall y, m"}
      spacing_m: {type: number, exclusiveMinimum: 0, maximum: 1000, default: 1.0, description: "mean spring length h, m"}
      thickness_m: {type: number, exclusiveMinimum: 0, maximum: 100, default: 1.0, description: "sheet thickness t (unit thickness in the paper), m"}
      perturbation: {type: number, minimum: 0, maximum: 0.45, default: 0.2, description: "node perturbation radius as a fraction of h"}
      orientation: {enum: ["y", "x"], default: "y", description: "y: node columns parallel to the wall (flat faces); x: rows along the push (zig-zag faces)"}
      flat_faces: {type: boolean, default: true, description: "keep the pushed and structure-facing faces flat under perturbation"}
  material:
    type: object
    additionalProperties: false
    default: {}
    properties:
      youngs_modulus_Pa: {type: number, exclusiveMinimum: 0, maximum: 1.0e+12, default: 1.0e+7}
      calibration: {enum: ["paper", "youngs"], default: "paper", description: "paper: eq. 3 as printed (the modulus is C11); youngs: the true plane-strain Young's modulus"}
      density_kg_m3: {type: number, exclusiveMinimum: 0, maximum: 100000, default: 920.0}
      damping_ratio: {type: number, minimum: 0, maximum: 10, default: 0.01, description: "damping ratio of each element's two-mass oscillator"}
      critical_strain: {type: number, exclusiveMinimum: 0, maximum: 1, default: 0.01, description: "dl_lim / l0 of a normal element"}
      weak_fraction: {type: number, minimum: 0, maximum: 1, default: 0.10}
      weak_factor: {type: number, exclusiveMinimum: 0, maximum: 1, default: 0.1, description: "dl_lim reduction of weak elements"}
      weak_cluster_radius_m: {type: number, minimum: 0, maximum: 100000, default: 5.0, description: "0: weak elements independent; > 0: weak clusters of this radius, m"}
      cov_stiffness: {type: number, minimum: 0, maximum: 1, default: 0.1}
      cov_damping: {type: number, minimum: 0, maximum: 1, default: 0.1}
      cov_strength: {type: number, minimum: 0, maximum: 1, default: 0.1}
  contact:
    type: object
    additionalProperties: false
    default: {}
    properties:
      mu_structure: {type: number, minimum: 0, maximum: 2, default: 0.02}
      mu_ice: {type: number, minimum: 0, maximum: 2, default: 0.1}
      lip_distance_factor: {type: number, exclusiveMinimum: 0, maximum: 1.5, default: 0.99, description: "crack lips touch closer than f*h (never-joined nodes) or f*min(l0, length at break) (lips of a broken element)"}
      lip_stiffness_factor: {type: number, exclusiveMinimum: 0, maximum: 100, default: 1.0, description: "lip spring stiffness as a multiple of the regular element stiffness"}
      search_skin_factor: {type: number, exclusiveMinimum: 0, maximum: 2, default: 0.3, description: "Verlet skin as a fraction of h"}
  structure:
    type: object
    additionalProperties: false
    default: {}
    properties:
      kind: {enum: ["wall", "indenter", "inclined"], default: "wall"}
      width_m: {type: ["number", "null"], exclusiveMinimum: 0, default: null, description: "indenter: width of the flat wall, m"}
      center_y_m: {type: ["number", "null"], default: null, description: "indenter/inclined: y of the wall centre, m, measured from the sheet's lowest node (default: the sheet's centre)"}
      angle_deg: {type: number, minimum: -60, maximum: 60, default: 0.0, description: "inclined: angle of the wall from the y axis, degrees"}
      mount: {enum: ["rigid", "spring"], default: "rigid", description: "rigid: the structure does not move; spring: a one-degree-of-freedom oscillator along x (mass_kg, stiffness_N_m, damping_ratio required)"}
      mass_kg: {type: number, exclusiveMinimum: 0, maximum: 1.0e+15, description: "spring mount: mass of the structure (per unit thickness, as the sheet), kg"}
      stiffness_N_m: {type: number, exclusiveMinimum: 0, maximum: 1.0e+18, description: "spring mount: stiffness of the mount, N/m"}
      damping_ratio: {type: number, minimum: 0, exclusiveMaximum: 1, description: "spring mount: damping ratio zeta of the mount, C = 2 zeta sqrt(K M)"}
  loading:
    type: object
    additionalProperties: false
    default: {}
    properties:
      displacement_m: {type: number, exclusiveMinimum: 0, maximum: 10000, default: 2.5, description: "stop when the pushed edge has moved this far, m"}
      end_time_s: {type: ["number", "null"], exclusiveMinimum: 0, default: null, description: "stop at this time instead, s"}
      gap_m: {type: number, minimum: 0, maximum: 1000, default: 0.0, description: "initial gap between the face and the structure, m"}
      initial_motion: {enum: ["edge", "sheet"], default: "edge", description: "edge: sheet at rest, left edge starts moving; sheet: the whole sheet drifts at v"}
  solver:
    type: object
    additionalProperties: false
    default: {}
    properties:
      integrator: {enum: ["hht", "hht-newton", "explicit"], default: "hht"}
      alpha: {type: number, minimum: 0, maximum: 0.3333333333333334, default: 0.1, description: "HHT alpha, in [0, 1/3]"}
      dt_factor: {type: number, exclusiveMinimum: 0, maximum: 100, default: 0.1, description: "dt = dt_factor * T_crit, T_crit = h sqrt(rho/E)"}
      explicit_dt_cap: {type: ["number", "null"], exclusiveMinimum: 0, maximum: 1, default: null, description: "explicit only: dt = min(dt_factor T_crit, explicit_dt_cap x the lattice's stability limit, crack-lip springs counted), for design studies whose parameters move the limit; null: a dt above the limit is refused"}
      record_every: {type: integer, minimum: 1, maximum: 1000000, default: 10}
      cg_tol: {type: number, exclusiveMinimum: 0, maximum: 0.1, default: 1.0e-6, description: "relative residual of the linear solve; the default keeps its error below 1 % of the time step's (docs/model.md section 11)"}
      cg_max_iter: {type: integer, minimum: 1, maximum: 100000, default: 500}
      newton_tol: {type: number, exclusiveMinimum: 0, maximum: 0.1, default: 1.0e-8, description: "hht-newton: relative residual force"}
      newton_max_iter: {type: integer, minimum: 1, maximum: 1000, default: 20}
      energy_tolerance: {type: number, exclusiveMinimum: 0, default: 0.05, description: "status diverged if the energy residual (energy the integrator created) exceeds this fraction of the energy put in (plus a floor); good runs measured <= 1.2e-5 at dt = T_crit/10 and < 4 % at the dt extremes"}
      max_steps: {type: integer, minimum: 1, maximum: 1000000000000000, default: 100000000, description: "pre-flight: refuse a run of more time steps (1e8: ~4,000 x the paper's longest run of 26,065 steps)"}
      n_snapshots: {type: integer, minimum: 0, maximum: 1000, default: 6, description: "crack-pattern snapshots per run (plus the peak)"}
  tradeoff:
    # Optional, no default: a config without it (the paper study) is unchanged. The
    # defaults of its keys are the trade-off study of config/tradeoff.yaml
    # (`snakemake -j2 tradeoff`, icelattice.tradeoff).
    type: object
    additionalProperties: false
    description: "speed-versus-accuracy trade-off study: seeded sheets run over grids of integrator, time step, lattice spacing and solver/contact tolerances"
    properties:
      seed: {type: integer, minimum: 0, default: 2008, description: "sheet k of every spacing is sampled with default_rng(realisation_seed(seed, 0, k))"}
      sheets: {type: integer, minimum: 1, maximum: 1000, default: 2, description: "seeded sheets per spacing; every setting runs on each"}
      velocity_m_s: {type: number, exclusiveMinimum: 0, maximum: 50, default: 0.5, description: "ice velocity of every run, m/s"}
      end_time_s: {type: number, exclusiveMinimum: 0, maximum: 100000, default: 2.0, description: "every run stops at this time, s (covering the peak)"}
      length_m: {type: number, exclusiveMinimum: 0, maximum: 100000, default: 70.0, description: "sheet extent along x for every spacing, m"}
      width_m: {type: number, exclusiveMinimum: 0, maximum: 100000, default: 40.0, description: "sheet extent along y for every spacing, m"}
      record_interval_s: {type: number, exclusiveMinimum: 0, maximum: 1000, default: 0.001, description: "a history row about every this many s (solver.record_every = max(1, round(interval / dt)))"}
      smoothing_s: {type: number, minimum: 0, maximum: 1000, default: 0.05, description: "window of the moving average of the smoothed force-history error, s (0: no smoothed error)"}
      targets: {type: array, minItems: 1, items: {type: number, exclusiveMinimum: 0, maximum: 1}, default: [0.01, 0.05, 0.2], description: "peak-force error targets of the recommendation table (fractions)"}
      max_energy_gain: {type: number, minimum: 0, maximum: 100, default: 0.05, description: "a setting that created more than this fraction of the energy put in (on any sheet, at any time) is not recommended"}
      time_measure: {enum: ["wall", "cpu"], default: "wall", description: "cost of a run in the plots and the table: wall (simulate's set-up + time loop) or cpu (the run's process CPU time; robust when other jobs share the cores)"}
      reference:
        type: object
        additionalProperties: false
        default: {}
        description: "the finest setting, run at every spacing; errors are measured against it on the same sheet"
        properties:
          integrator: {enum: ["hht", "hht-newton", "explicit"], default: "explicit"}
          dt_factor: {type: number, exclusiveMinimum: 0, maximum: 100, default: 0.0125, description: "dt = dt_factor x T_crit"}
      grids:
        type: object
        minProperties: 1
        description: "named grids (names: lower case, digits, _), each the cross product of its axes; spacing_m, integrator and dt_factor are required (checked by icelattice.tradeoff), other axes not given take the base config's value; the union of the grids (duplicates once) is run"
        additionalProperties:
          type: object
          additionalProperties: false
          properties:
            spacing_m: {type: array, minItems: 1, items: {type: number, exclusiveMinimum: 0, maximum: 1000}, description: "sheet.spacing_m values, m"}
            integrator: {type: array, minItems: 1, items: {enum: ["hht", "hht-newton", "explicit"]}}
            dt_factor: {type: array, minItems: 1, items: {type: number, exclusiveMinimum: 0, maximum: 100}, description: "solver.dt_factor values (dt / T_crit)"}
            alpha: {type: array, minItems: 1, items: {type: number, minimum: 0, maximum: 0.3333333333333334}}
            cg_tol: {type: array, minItems: 1, items: {type: number, exclusiveMinimum: 0, maximum: 0.1}}
            newton_tol: {type: array, minItems: 1, items: {type: number, exclusiveMinimum: 0, maximum: 0.1}}
            newton_max_iter: {type: array, minItems: 1, items: {type: integer, minimum: 1, maximum: 1000}}
            lip_stiffness_factor: {type: array, minItems: 1, items: {type: number, exclusiveMinimum: 0, maximum: 100}}
            search_skin_factor: {type: array, minItems: 1, items: {type: number, exclusiveMinimum: 0, maximum: 2}}
        default:
          time_step: {spacing_m: [2.0, 1.0], integrator: ["hht", "hht-newton", "explicit"], dt_factor: [0.2, 0.1, 0.05, 0.025, 0.0125]}
          time_step_finest: {spacing_m: [0.5], integrator: ["hht", "hht-newton", "explicit"], dt_factor: [0.2, 0.1, 0.05]}
          time_step_finest_small: {spacing_m: [0.5], integrator: ["hht", "explicit"], dt_factor: [0.025]}
          large_step: {spacing_m: [2.0, 1.0, 0.5], integrator: ["hht", "hht-newton"], dt_factor: [0.5, 1.0, 2.0, 5.0]}
          cg_tolerance: {spacing_m: [1.0], integrator: ["hht", "hht-newton"], dt_factor: [0.1], cg_tol: [1.0e-4, 1.0e-8, 1.0e-10]}
          newton_tolerance: {spacing_m: [1.0], integrator: ["hht-newton"], dt_factor: [0.1], newton_tol: [1.0e-3, 1.0e-5]}
          lip_stiffness: {spacing_m: [1.0], integrator: ["hht", "explicit"], dt_factor: [0.1], lip_stiffness_factor: [0.3, 3.0]}
          search_skin: {spacing_m: [1.0], integrator: ["hht", "explicit"], dt_factor: [0.1], search_skin_factor: [0.1, 1.0]}
  sensitivity:
    # Optional, no default: a config without it is unchanged. The defaults of its keys are the
    # study of config/sensitivity.yaml (`snakemake -j2 sensitivity`, icelattice.sensitivity).
    type: object
    additionalProperties: false
    description: "global sensitivity study: SALib Morris screening of the explored config keys, then Sobol indices of the few that matter, several common sheets per design point"
    properties:
      seed: {type: integer, minimum: 0, default: 2008, description: "seed of the SALib samplers and bootstraps (the sheets' seeds are study.seed's)"}
      sheets: {type: integer, minimum: 1, maximum: 1000, default: 3, description: "common sheets per design point and velocity (the same seeds at every point)"}
      parameters:
        type: object
        description: "explored config keys: section.key -> [low, high] (two numbers: a continuous range) or a list of choices; checked against this schema by icelattice.sensitivity"
        additionalProperties: {type: array}
        default:
          material.weak_factor: [0.05, 0.5]
          material.weak_cluster_radius_m: [0.0, 10.0]
          material.weak_fraction: [0.05, 0.2]
          contact.lip_distance_factor: [0.95, 1.0]
          contact.lip_stiffness_factor: [0.3, 3.0]
          material.cov_strength: [0.05, 0.3]
          material.cov_stiffness: [0.05, 0.3]
          sheet.perturbation: [0.1, 0.3]
          material.damping_ratio: [0.005, 0.05]
          sheet.orientation: ["y", "x"]
          sheet.flat_faces: [true, false]
          loading.initial_motion: ["edge", "sheet"]
          material.calibration: ["paper", "youngs"]
      fixed:
        type: object
        description: "config keys fixed at these values at every design point (section.key -> value): the cheap solver setting (explicit T_crit/5, capped at 0.9 x each lattice's stability limit: the explored keys move the limit)"
        default: {solver.integrator: explicit, solver.dt_factor: 0.2, solver.explicit_dt_cap: 0.9}
      trend_velocities_m_s: {type: array, minItems: 2, maxItems: 2, items: {type: number, exclusiveMinimum: 0, maximum: 50}, default: [0.2, 0.1], description: "peak_force_median_ratio = median peak at the first / at the second velocity"}
      points_per_job: {type: integer, minimum: 1, maximum: 100000, default: 2, description: "design points run by one workflow job (all velocities and sheets)"}
      runtime_min_per_point: {type: number, exclusiveMinimum: 0, maximum: 100000, default: 2, description: "workflow: scheduler runtime estimate per design point, minutes"}
      bootstrap: {type: integer, minimum: 10, maximum: 100000, default: 1000, description: "bootstrap resamples of the confidence intervals"}
      morris:
        type: object
        additionalProperties: false
        default: {}
        properties:
          trajectories: {type: integer, minimum: 2, maximum: 10000, default: 8}
          levels: {type: integer, minimum: 2, maximum: 100, default: 4, description: "Morris grid levels (even)"}
      sobol:
        type: object
        additionalProperties: false
        default: {}
        properties:
          parameters: {type: ["array", "null"], items: {type: string}, default: null, description: "keys of the Sobol stage; null: the top Morris-ranked ones"}
          top: {type: integer, minimum: 1, maximum: 100, default: 3, description: "Sobol stage: this many parameters, by the Morris ranking (when parameters is null)"}
          base_samples: {type: integer, minimum: 0, maximum: 100000, default: 8, description: "Saltelli base sample N: N (k + 2) points; 0: no Sobol stage"}
  calibrate:
    # Optional, no default: the defaults of its keys are config/calibrate.yaml's
    # (`snakemake -j2 calibrate`, icelattice.calibration).
    type: object
    additionalProperties: false
    description: "history matching against target peak forces and times of peak (Table 2): GP emulators, implausibility, successive waves, confirmation study of the best point"
    properties:
      seed: {type: integer, minimum: 0, default: 2008, description: "seed of the designs, candidates and GP optimiser restarts"}
      sheets: {type: integer, minimum: 2, maximum: 1000, default: 3, description: "common sheets per design point and velocity (>= 2: the sheet-to-sheet variance)"}
      parameters:
        type: object
        description: "calibrated config keys (as sensitivity.parameters)"
        additionalProperties: {type: array}
        default:
          contact.lip_distance_factor: [0.97, 1.0]
          material.weak_fraction: [0.05, 0.2]
          material.weak_cluster_radius_m: [0.0, 10.0]
          contact.lip_stiffness_factor: [0.3, 3.0]
      fixed:
        type: object
        description: "config keys fixed at every wave's design point (the cheap solver setting, capped at 0.9 x each lattice's stability limit)"
        default: {solver.integrator: explicit, solver.dt_factor: 0.2, solver.explicit_dt_cap: 0.9}
      targets:
        type: array
        minItems: 1
        description: "observed peak force and time of peak per velocity; every study velocity needs a row"
        items:
          type: object
          additionalProperties: false
          required: [velocity_m_s, peak_force_N, time_of_peak_s]
          properties:
            velocity_m_s: {type: number, exclusiveMinimum: 0, maximum: 50}
            peak_force_N: {type: number, exclusiveMinimum: 0}
            time_of_peak_s: {type: number, exclusiveMinimum: 0}
        default:
          - {velocity_m_s: 0.1, peak_force_N: 1.898e+6, time_of_peak_s: 3.43}
          - {velocity_m_s: 0.2, peak_force_N: 3.122e+6, time_of_peak_s: 3.38}
          - {velocity_m_s: 0.3, peak_force_N: 2.678e+6, time_of_peak_s: 1.81}
          - {velocity_m_s: 0.4, peak_force_N: 2.914e+6, time_of_peak_s: 1.76}
          - {velocity_m_s: 0.5, peak_force_N: 2.670e+6, time_of_peak_s: 1.71}
      matched: {type: array, minItems: 1, items: {enum: ["peak_force_N", "time_of_peak_s"]}, default: ["peak_force_N", "time_of_peak_s"], description: "quantities matched (an output per quantity and velocity)"}
      observation_rel_sd:
        type: object
        additionalProperties: false
        default: {}
        description: "observation error standard deviation as a fraction of the target (V_obs = (rel_sd z)^2)"
        properties:
          peak_force_N: {type: number, minimum: 0, maximum: 10, default: 0.05}
          time_of_peak_s: {type: number, minimum: 0, maximum: 10, default: 0.1}
      waves: {type: integer, minimum: 1, maximum: 20, default: 3, description: "history-matching waves"}
      first_wave_points: {type: integer, minimum: 3, maximum: 100000, default: 24, description: "Latin hypercube design points of wave 0"}
      wave_points: {type: integer, minimum: 1, maximum: 100000, default: 12, description: "design points of each later wave, drawn from the not-yet-ruled-out candidates"}
      candidates: {type: integer, minimum: 10, maximum: 10000000, default: 20000, description: "Latin hypercube candidates screened by the emulators each wave"}
      cutoff: {type: number, exclusiveMinimum: 0, maximum: 100, default: 3.0, description: "a point is ruled out when its implausibility exceeds this (Pukelsheim's 3 sigma)"}
      implausibility_order: {type: integer, minimum: 1, maximum: 10, default: 1, description: "1: the largest implausibility over the outputs; 2: the second largest; ..."}
      points_per_job: {type: integer, minimum: 1, maximum: 100000, default: 1}
      runtime_min_per_point: {type: number, exclusiveMinimum: 0, maximum: 100000, default: 10}
      confirmation:
        type: object
        additionalProperties: false
        default: {}
        description: "the confirmation study of the best point (a default study in results/calibration/confirmation/)"
        properties:
          realisations: {type: integer, minimum: 1, maximum: 100000, default: 30}
          batch_size: {type: integer, minimum: 1, maximum: 100000, default: 1}
          fixed: {type: object, default: {solver.integrator: hht, solver.dt_factor: 0.1}, description: "config keys of the confirmation (the paper's solver setting)"}
  settings_statistics:
    # Optional, no default: the defaults of its keys are config/settings_statistics.yaml's
    # (`snakemake -j2 settings_statistics`, icelattice.settings_statistics).
    type: object
    additionalProperties: false
    description: "solver settings judged by the error of the study's statistics: N common sheets per velocity at each setting and the reference"
    properties:
      sheets: {type: integer, minimum: 2, maximum: 100000, default: 30, description: "common sheets per velocity (the study's realisations 0..N-1)"}
      sheets_per_job: {type: integer, minimum: 1, maximum: 100000, default: 5}
      reference: {type: object, default: {solver.integrator: explicit, solver.dt_factor: 0.0125}, description: "the reference setting (config keys)"}
      settings:
        type: object
        minProperties: 1
        description: "named settings (names: lower case, digits, _, -), each a mapping of config keys"
        additionalProperties: {type: object}
        default:
          explicit_dt0.2: {solver.integrator: explicit, solver.dt_factor: 0.2}
          explicit_dt0.1: {solver.integrator: explicit, solver.dt_factor: 0.1}
          hht_dt0.1: {solver.integrator: hht, solver.dt_factor: 0.1}
      targets: {type: array, minItems: 1, items: {type: number, exclusiveMinimum: 0, maximum: 1}, default: [0.01, 0.05, 0.2], description: "error targets of the median peak force (fractions) for the recommendation table"}
      bootstrap: {type: integer, minimum: 10, maximum: 1000000, default: 2000}
      seed: {type: integer, minimum: 0, default: 2008, description: "bootstrap seed"}
      runtime_min_per_sheet: {type: number, exclusiveMinimum: 0, maximum: 100000, default: 2}
  vibration:
    # Optional, no default: a config without it is unchanged. With it (and structure.mount:
    # spring), `snakemake -j2` also runs the ice-induced vibration analysis
    # (icelattice.vibration; config/vibration.yaml). Analysis only: no key here changes a run.
    type: object
    additionalProperties: false
    description: "ice-induced vibration analysis of a spring-mounted study: the failure frequency (load-drop rate), the regime of each run (intermittent / lock-in / continuous), PSDs of force and displacement"
    properties:
      drop_fraction: {type: number, exclusiveMinimum: 0, exclusiveMaximum: 1, default: 0.1, description: "a load drop is a fall of at least this fraction of the run's peak force (the hysteresis of the peak-valley detector)"}
      segment_s: {type: number, exclusiveMinimum: 0, maximum: 100000, default: 4.0, description: "Welch segment of the force and displacement PSDs, s (frequency resolution 1/segment; cut to a shorter record)"}
      lockin_frequency_band: {type: number, exclusiveMinimum: 0, maximum: 1, default: 0.2, description: "lock-in: displacement frequency within this fraction of f_n and force frequency within it of the displacement's"}
      lockin_velocity_ratio:
        type: array
        minItems: 2
        maxItems: 2
        items: {type: number, minimum: 0, maximum: 100}
        default: [1.0, 1.5]
        description: "lock-in: [low, high] of the peak structure velocity over the ice velocity (1-1.5 observed at full scale; Toyama ~1.2)"
      intermittent_frequency_ratio_max: {type: number, exclusiveMinimum: 0, maximum: 10, default: 0.5, description: "intermittent crushing: failure frequency at most this fraction of f_n (a build-up over at least two natural periods is quasi-static)"}
      intermittent_correlation_min: {type: number, minimum: -1, maximum: 1, default: 0.7, description: "intermittent crushing: correlation of structure displacement and contact force at least this (the displacement follows the load)"}
      min_drops: {type: integer, minimum: 1, maximum: 1000000, default: 2, description: "intermittent crushing: at least this many load drops (a sawtooth)"}
