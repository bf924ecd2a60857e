"""A scene is data: sheet + structure + loading + stop rule + solver settings.

:func:`build_scene` turns a resolved config (see :mod:`icelattice.config`)
and a sheet into a :class:`Scene`; nothing here steps in time.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING

import numpy as np

from .material import regular_stiffness
from .sheet import ROLE_FACE, ROLE_PUSHED, Sheet

# contact.structure (its kernels, numba) is imported where a scene is built: the workflow's
# Snakefile reads end_time from here while it parses, and importing numba is 0.25 s of that
if TYPE_CHECKING:
    from .contact.structure import Structure


@dataclass
class Scene:
    """Everything one simulation needs.

    velocity_m_s : prescribed x-velocity of the pushed edge (m/s);
    initial_motion : "edge" (sheet at rest) or "sheet" (all nodes at v);
    end_time_s : stop time (s), from ``displacement_m / v`` or ``end_time_s``;
    dt_s : time step (s) = dt_factor * T_crit (explicit with ``solver.explicit_dt_cap``:
    at most that fraction of the lattice's stability limit);
    dt_limit_s : the explicit stability limit (s) when :func:`build_scene` computed it
    (explicit with a cap), else None (the stepper computes it);
    t_crit_s : ``h sqrt(rho/E)`` (eq. 20);
    k_regular_N_m, c_regular_N_s_m : nominal element constants, used for
    crack-lip springs;
    contact_enabled, lips_enabled : model the structure contact / crack lips
    (both on for the paper's scene; tests of the bare lattice switch them off).
    """

    sheet: Sheet
    structure: Structure
    velocity_m_s: float
    end_time_s: float
    dt_s: float
    t_crit_s: float
    initial_motion: str = "edge"
    mu_structure: float = 0.02
    mu_ice: float = 0.1
    lip_distance_factor: float = 1.0
    lip_skin_m: float = 0.3
    k_lip_N_m: float = 0.0
    c_lip_N_s_m: float = 0.0
    integrator: str = "hht"
    alpha: float = 0.1
    record_every: int = 10
    cg_tol: float = 1e-8
    cg_max_iter: int = 500
    newton_tol: float = 1e-8
    newton_max_iter: int = 20
    energy_tolerance: float = 0.05
    n_snapshots: int = 6
    dt_limit_s: float | None = None
    contact_enabled: bool = True
    lips_enabled: bool = True
    #: "rigid", or "spring": the structure is a 1-DOF oscillator along x of mass
    #: ``mount_mass_kg`` (kg), stiffness ``mount_stiffness_N_m`` (N/m) and damping ratio
    #: ``mount_damping_ratio`` (:mod:`icelattice.contact.mount`)
    mount: str = "rigid"
    #: Welch segment (s) of the dominant frequencies in the summary (study.psd_segment_s)
    psd_segment_s: float = 2.0
    mount_mass_kg: float = 0.0
    mount_stiffness_N_m: float = 0.0
    mount_damping_ratio: float = 0.0
    #: constant applied nodal forces (N, 2), N, or None; their work counts as external work
    applied_force_N: np.ndarray | None = None
    meta: dict = field(default_factory=dict)


def critical_time(spacing_m: float, density_kg_m3: float, youngs_modulus_Pa: float) -> float:
    """Eq. 20: ``T_crit = h sqrt(rho / E)`` (s)."""
    return spacing_m * math.sqrt(density_kg_m3 / youngs_modulus_Pa)


def structure_for_sheet(config: dict, sheet: Sheet) -> Structure:
    """The configured structure, placed ``loading.gap_m`` from the sheet's nearest face node
    (an indenter's sides as long as the sheet plus 10 m: a node beside it would reach their
    ends only after the pushed edge has passed the front).

    ``structure.center_y_m`` (default ``sheet.width_m / 2``) is measured from the sheet's
    lowest node, as the config checks it (in [0, width_m]): a sheet whose nodes do not start
    at y = 0 (a sheet file of another code, a translated sheet) meets the same structure
    (a sampled sheet's lowest node is at y = 0 exactly: the same numbers)."""
    st, lo = config["structure"], config["loading"]
    face = sheet.positions_m[sheet.role == ROLE_FACE]
    if face.size == 0:  # a sheet without a face role: its right-most nodes
        face = sheet.positions_m[sheet.positions_m[:, 0] >= sheet.positions_m[:, 0].max() - 1e-9]
    y0 = float(sheet.positions_m[:, 1].min())
    yc = 0.5 * sheet.width_m if st["center_y_m"] is None else st["center_y_m"]
    from .contact.structure import make_structure  # numba: not at import (see above)

    return make_structure(st["kind"], face_x_m=float(face[:, 0].max()), width_m=sheet.width_m,
                          gap_m=lo["gap_m"], structure_width_m=st["width_m"],
                          center_y_m=y0 + yc, angle_deg=st["angle_deg"],
                          face_points_m=face, side_length_m=float(sheet.length_m) + 10.0)


def pushed_edge_clearance_m(sheet: Sheet, structure: Structure) -> float:
    """How far (m) the pushed edge can move along +x before one of its nodes reaches the
    structure: the least distance along +x from a pushed node to a face it runs into (a
    face not parallel to the push whose span along y covers the node), at the structure's
    initial position; inf if no pushed node runs into a face."""
    pushed = sheet.positions_m[sheet.role == ROLE_PUSHED]
    best = math.inf
    for (p0, p1), n in zip(structure.segments_m, structure.normals):
        dy = p1[1] - p0[1]
        if abs(n[0]) < 1e-12 or dy == 0.0:  # parallel to the push (an indenter's sides)
            continue
        t = (pushed[:, 1] - p0[1]) / dy
        hit = (t >= 0.0) & (t <= 1.0)
        if hit.any():
            x_face = p0[0] + t[hit] * (p1[0] - p0[0])
            best = min(best, float(np.min(x_face - pushed[hit, 0])))
    return best


def refuse_push_into_structure(scene: Scene, n_steps: int) -> None:
    """Raise :class:`~icelattice.preflight.PreflightError` (a ConfigError, one line) if
    ``n_steps`` steps of ``scene`` would move its pushed edge :func:`pushed_edge_clearance_m`
    or further: the edge is prescribed (it moves whatever the force) and the contact does
    not act on it, so it would be driven into the structure. Scenes without structure
    contact (``contact_enabled`` off) or without pushed nodes are not checked."""
    if not scene.contact_enabled or not np.any(scene.sheet.role == ROLE_PUSHED):
        return
    from .preflight import check_push_reach

    v = float(scene.velocity_m_s)
    check_push_reach(v * n_steps * scene.dt_s, pushed_edge_clearance_m(scene.sheet, scene.structure),
                     v, f"loading.displacement_m, or loading.end_time_s x v: {n_steps:,} steps of "
                        f"{scene.dt_s:.4g} s at v = {v:g} m/s",
                     "from the sheet's pushed nodes to the structure's faces")


def end_time(config: dict, velocity_m_s: float) -> float:
    """Simulated time of a run, s: ``loading.end_time_s``, or ``loading.displacement_m / v``."""
    lo = config["loading"]
    if lo["end_time_s"] is not None:
        return float(lo["end_time_s"])
    return lo["displacement_m"] / float(velocity_m_s)


def build_scene(config: dict, sheet: Sheet, velocity_m_s: float) -> Scene:
    """Scene of ``sheet`` pushed at ``velocity_m_s`` against the configured structure."""
    sh, mat, con, st, lo, so = (config[k] for k in
                                ("sheet", "material", "contact", "structure", "loading", "solver"))
    h = sheet.spacing_m
    structure = structure_for_sheet(config, sheet)
    t_crit = critical_time(h, mat["density_kg_m3"], mat["youngs_modulus_Pa"])
    k_reg = regular_stiffness(mat["youngs_modulus_Pa"], mat["calibration"], sheet.thickness_m)
    # the nominal element dashpot of icelattice.material: damping ratio of two regular nodes
    mu_red = 0.5 * mat["density_kg_m3"] * sheet.thickness_m * (math.sqrt(3.0) / 2.0) * h * h
    c_reg = 2.0 * mat["damping_ratio"] * math.sqrt(k_reg * mu_red)
    scene = Scene(
        sheet=sheet, structure=structure, velocity_m_s=float(velocity_m_s),
        end_time_s=end_time(config, velocity_m_s), dt_s=so["dt_factor"] * t_crit, t_crit_s=t_crit,
        initial_motion=lo["initial_motion"], mu_structure=con["mu_structure"],
        mu_ice=con["mu_ice"], lip_distance_factor=con["lip_distance_factor"],
        lip_skin_m=con["search_skin_factor"] * h,
        k_lip_N_m=con["lip_stiffness_factor"] * k_reg, c_lip_N_s_m=c_reg,
        integrator=so["integrator"], alpha=so["alpha"], record_every=so["record_every"],
        cg_tol=so["cg_tol"], cg_max_iter=so["cg_max_iter"], newton_tol=so["newton_tol"],
        newton_max_iter=so["newton_max_iter"], energy_tolerance=so["energy_tolerance"],
        n_snapshots=so["n_snapshots"], psd_segment_s=config["study"]["psd_segment_s"],
        **_mount_fields(st),
    )
    return capped_explicit_step(scene, so.get("explicit_dt_cap"))


def capped_explicit_step(scene: Scene, cap: float | None) -> Scene:
    """``scene`` with its explicit dt at most ``cap`` x the lattice's stability limit.

    A design study that varies the stiffness scatter, the node perturbation or the crack-lip
    stiffness moves the limit far from the nominal element's (measured: 0.04-0.5 T_crit over
    config/sensitivity.yaml's ranges), so one ``dt_factor`` cannot suit every point; with a
    cap the points where ``dt_factor * T_crit`` is stable keep it (same steps, same bits)
    and the others step at ``cap`` x their limit. ``None`` (the default) or an implicit
    integrator: unchanged (the explicit stepper then refuses a dt above the limit).
    """
    if cap is None or scene.integrator != "explicit":
        return scene
    from .integrators.explicit import scene_time_step_limit

    limit = scene_time_step_limit(scene)
    return replace(scene, dt_s=min(scene.dt_s, float(cap) * limit), dt_limit_s=limit)


def _mount_fields(st: dict) -> dict:
    """The Scene fields of ``structure.mount`` (none for the rigid structure)."""
    if st.get("mount", "rigid") != "spring":
        return {}
    return dict(mount="spring", mount_mass_kg=float(st["mass_kg"]),
                mount_stiffness_N_m=float(st["stiffness_N_m"]),
                mount_damping_ratio=float(st["damping_ratio"]))
