"""Derive the shipped machine files (stewart_env/machines/*.toml) from their published sources.

    python docs/derive_machines.py          # rewrites the four files

Every number below is either the source's, or derived from the source's numbers by the rule
written next to it; what the sources do not give is marked ASSUMPTION, here and in the file.
The files are data: this script only documents (and reproduces) how they were made.
"""

from __future__ import annotations

import math
import os

import numpy as np

from stewart_env.gains import TABLE1_BOX
from stewart_env.machine import Machine, MachineTask, derived_gain_box, derived_task
from stewart_env.model import StewartModel

OUT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "stewart_env", "machines")


def cylinder(density: float, length: float, r_out: float, r_in: float = 0.0) -> tuple[float, np.ndarray]:
    """Mass and principal inertias (axial, transverse, transverse) about the centre of a (hollow)
    cylinder of uniform density."""
    m = density * math.pi * (r_out**2 - r_in**2) * length
    axial = m * (r_out**2 + r_in**2) / 2
    trans = m * (3 * (r_out**2 + r_in**2) + length**2) / 12
    return m, np.array([axial, trans, trans])


def plate_inertia(m: float, r_out: float, r_in: float, t: float) -> np.ndarray:
    """A plate (annulus) in platform axes: x, y transverse, z axial."""
    ax = m * (r_out**2 + r_in**2) / 2
    tr = m * (3 * (r_out**2 + r_in**2) + t**2) / 12
    return np.diag([tr, tr, ax])


def paired_joints(radius: float, offset_deg: float, start_deg: float) -> np.ndarray:
    """Six joints in three pairs at ``start + 120 k -+ offset`` (deg): the construction of both
    sources (MathWorks' stewart_platform_setup and Dehaeze's initializeParameters)."""
    pts = []
    for k in range(3):
        for s in (-1, 1):
            a = math.radians(start_deg + 120.0 * k + s * offset_deg)
            pts.append([radius * math.cos(a), radius * math.sin(a), 0.0])
    return np.array(pts)


def permute_top(top: np.ndarray) -> np.ndarray:
    """Both sources connect base point i to top point i - 1 (cyclic): ``[top6, top1..top5]``."""
    return np.vstack([top[5:], top[:5]])


def table1(geometry: str) -> Machine:
    m = StewartModel.table1(geometry=geometry)
    src = (
        "Omran et al., Genetic Algorithm Based Optimal Control for a 6-DOF Non Redundant Stewart Manipulator, "
        "Table I (joint radii 1 m, joint angles, leg bodies, platform mass, stroke, gain box) and Sections IV-V "
        "(0.01 m circle of eq. 17; payload tests). "
        + ("b_6 = -118 deg: the printed -18 deg read as a misprint (3-fold symmetry; see docs/model.md)."
           if geometry == "table1" else "b_6 = -18 deg as printed (home close to a singularity).")
        + " Platform inertia: a uniform thin disc of the joint radius (ASSUMPTION, the paper gives none). "
        "Nominal step 0.1 m of every leg (a unit step leaves the stroke; see docs/reproduction.md); "
        "max_payload 500 kg and max_amplitude 0.5 m are this project's observation normalisations."
    )
    return Machine(m, TABLE1_BOX, MachineTask(0.1, 0.01, 500.0, 0.5, 1.0), source=src,
                   description="The seed paper's Table I machine" + (" (literal b_6)" if geometry != "table1" else ""))


def mathworks() -> Machine:
    # MathWorks, Simscape Multibody (SimMechanics) "Stewart platform in controls case study",
    # stewart_platform_setup.m (Copyright 2002-2003 The MathWorks, Inc.):
    alpha_b, alpha_t = 2.5, 10.0  # deg, +- offsets from the 120 deg spacing (base, top)
    height, r_b, r_t = 2.0, 3.0, 1.0  # m
    density = 76e3 / 9.81  # kg/m^3, "steel density"
    t_top = 0.05  # m, top plate thickness
    r_leg_out, r_leg_in = 0.05, 0.03  # m: lower leg a tube, upper leg a rod of the tube's bore
    B = paired_joints(r_b, alpha_b, 0.0)
    P = permute_top(paired_joints(r_t, alpha_t, 60.0))
    L0 = float(np.linalg.norm(P[0] + [0, 0, height] - B[0]))
    # both leg bodies are 0.75 L0 long with their centres 3/8 L0 from their joints (the source's
    # lower_leg / upper_leg origins)
    ml, Il = cylinder(density, 0.75 * L0, r_leg_out, r_leg_in)
    mu, Iu = cylinder(density, 0.75 * L0, r_leg_in)
    mp, _ = cylinder(density, t_top, r_t)
    Ip = plate_inertia(mp, r_t, 0.0, t_top)
    model = StewartModel(
        base_joints=B, platform_joints=P, lower_mass=ml, lower_com=0.375 * L0, lower_inertia=Il,
        upper_mass=mu, upper_com=0.375 * L0, upper_inertia=Iu, platform_mass=mp, platform_inertia=Ip,
        stroke=(0.8 * L0, 1.2 * L0), home=[0.0, 0.0, height, 0.0, 0.0, 0.0], name="mathworks-stewart",
    )  # fmt: skip
    src = (
        "MathWorks, Simscape Multibody example 'Stewart platform in controls case study', stewart_platform_setup.m "
        "(Copyright 2002-2003 The MathWorks, Inc.): joint radii 3 m (base) and 1 m (top), +-2.5 deg and +-10 deg "
        "pair offsets, top points 60 deg apart from the base pairs, leg i from base point i to top point i-1, "
        "home height 2 m, steel of 76e3/9.81 kg/m^3, a 0.05 m top plate, legs of two 0.75 L0 bodies (a 0.05/0.03 m "
        "tube and a 0.03 m rod) with centres 3/8 L0 from their joints. Masses and inertias computed from those "
        "shapes. ASSUMPTION: the stroke, which the source does not give, is 0.8 L0 to 1.2 L0 (the bodies allow "
        "0.75 L0 to 1.5 L0). The source's own PID gains (Kp 4e6 N/m, Kd 1e4 N s/m) are not used; the gain box "
        "follows the leg-mass rule."
    )
    return Machine(model, derived_gain_box(model), derived_task(model), source=src,
                   description="A large motion base (3 m base, 2 m tall) from a published reference model")


#: The micro-hexapod's source, pinned: T. Dehaeze, stewart-simscape, the commit that added
#: src/initializeMicroHexapod.m (the file was removed from the repository later).
MICRO_SOURCE_COMMIT = "ea06e05f3421479deb6be37e4680369fd48f9598"

#: The numbers of src/initializeMicroHexapod.m at that commit, as written there (mm, deg, kg/m^3,
#: m, N/m); docs/machines.md quotes them and tests/test_machines.py checks the file against them.
MICRO_SOURCE = {
    "stewart.h": 350.0,  # Total height of the platform [mm]
    "BP.thickness": 26.0,  # [mm]
    "BP.leg.rad": 175.5,  # Radius where the legs articulations are positionned [mm]
    "BP.leg.ang": 9.5,  # Angle Offset [deg]
    "TP.rad.int": 82.0,  # Internal Radius [mm]
    "TP.rad.ext": 150.0,  # [mm]
    "TP.thickness": 26.0,  # [mm]
    "TP.leg.rad": 118.0,  # [mm]
    "TP.leg.ang": 12.1,  # Angle Offset [deg]
    "TP.density": 8000.0,  # [kg/m^3]
    "Leg.stroke": 10e-3,  # Maximum Stroke of each leg [m]
    "Leg.k.ax": 5e7,  # Stiffness of each leg [N/m]
    "Leg.rad.bottom": 25.0,  # Radius of the cylinder of the bottom part [mm]
    "Leg.rad.top": 17.0,  # Radius of the cylinder of the top part [mm]
    "Leg.density": 8000.0,  # [kg/m^3]
    "Leg.sphere.bottom": 25.0,  # Size of the sphere at the end of the leg [mm] (= Leg.rad.bottom)
    "Leg.sphere.top": 17.0,  # (= Leg.rad.top)
    "SP.height.bottom": 27.0,  # [mm]
    "SP.height.top": 27.0,  # [mm]
    "SP.density.top": 8000.0,  # [kg/m^3]
}


def revolved(density: float, r_max: float, z_top, n: int = 4000) -> tuple[float, float, float, float]:
    """Mass, centroid height, axial inertia and transverse inertia (about the centroid) of the
    solid of revolution ``0 <= z <= z_top(r)``, ``0 <= r <= r_max`` (midpoint rule in r; exact in z)."""
    r = (np.arange(n) + 0.5) * r_max / n
    dr = r_max / n
    h = np.array([z_top(x) for x in r])
    ring = 2 * math.pi * r * dr  # the area of each ring, times its height: its volume
    m = density * float(np.sum(ring * h))
    zc = density * float(np.sum(ring * h**2 / 2)) / m
    axial = density * float(np.sum(ring * h * r**2))
    # transverse about the centroid: (r^2 / 2) from the ring's radius, (z - zc)^2 over its height
    trans = density * float(np.sum(ring * (h * r**2 / 2 + ((h - zc) ** 3 + zc**3) / 3)))
    return m, zc, axial, trans


def micro_hexapod() -> Machine:
    """The micro-hexapod of T. Dehaeze's stewart-simscape (commit MICRO_SOURCE_COMMIT,
    src/initializeMicroHexapod.m and src/initializeParameters.m), with the moving masses of the
    source's bodies: plates, strut bodies, the joint spheres on the struts and the top joint
    supports. Lengths in mm where the source writes mm."""
    S = MICRO_SOURCE
    h, bp_t, tp_t = S["stewart.h"], S["BP.thickness"], S["TP.thickness"]
    density = S["TP.density"]
    r_bot, r_top = S["Leg.rad.bottom"], S["Leg.rad.top"]
    sph_b, sph_t = S["Leg.sphere.bottom"], S["Leg.sphere.top"]
    sp_h_b, sp_h_t = S["SP.height.bottom"], S["SP.height.top"]
    sp_t_b, sp_t_t = sp_h_b - sph_b, sp_h_t - sph_t  # SP.thickness = SP.height - Leg.sphere (2 mm, 10 mm)
    # joint-to-joint height (initializeParameters): h - plates - sphere radii - support thicknesses = 244 mm
    height = (h - bp_t - tp_t - sph_b - sph_t - sp_t_b - sp_t_t) * 1e-3
    B = paired_joints(S["BP.leg.rad"] * 1e-3, S["BP.leg.ang"], 0.0)
    Pj = permute_top(paired_joints(S["TP.leg.rad"] * 1e-3, S["TP.leg.ang"], 60.0))  # joints, in the joint plane
    L0 = float(np.linalg.norm(Pj[0] + [0, 0, height] - B[0]))
    # --- the moving platform: the top plate (the 82-150 mm annulus, 26 mm) and the six top joint
    # supports (Leg.support.top: a 17 mm-radius cylinder, 27 mm high, with a conical seat for the
    # joint sphere, 10 mm deep at the axis: the solid 0 <= z <= 10 + r mm from the plate side).
    # Above the joint centres: the support's seat rim is at the sphere centre, so the plate spans
    # 27 to 53 mm above the joints.
    rin, rout, t = S["TP.rad.int"] * 1e-3, S["TP.rad.ext"] * 1e-3, tp_t * 1e-3
    m_plate = density * math.pi * (rout**2 - rin**2) * t
    z_plate = (sp_h_t + tp_t / 2) * 1e-3  # 40 mm above the joint plane
    I_plate = plate_inertia(m_plate, rout, rin, t)
    m_sup, zc_sup, ax_sup, tr_sup = revolved(density, r_top * 1e-3, lambda r: sp_t_t * 1e-3 + r)
    z_sup = sp_h_t * 1e-3 - zc_sup  # its centroid above the joint (the plate side is at 27 mm)
    mp = m_plate + 6 * m_sup
    z_com = (m_plate * z_plate + 6 * m_sup * z_sup) / mp  # the platform frame's origin: the moving mass's centre
    Ip = I_plate + m_plate * np.diag([1.0, 1.0, 0.0]) * (z_plate - z_com) ** 2
    for p in Pj:  # each support: its own inertia (axis along z) plus its offset from the centre
        d = np.array([p[0], p[1], z_sup - z_com])
        Ip = Ip + np.diag([tr_sup, tr_sup, ax_sup]) + m_sup * (d @ d * np.eye(3) - np.outer(d, d))
    Ip = 0.5 * (Ip + Ip.T)
    Ip[np.abs(Ip) < 1e-15 * np.abs(Ip).max()] = 0.0  # the 3-fold symmetry's zeros, exactly
    Ip[0, 0] = Ip[1, 1] = 0.5 * (Ip[0, 0] + Ip[1, 1])  # and its equal transverse inertias
    P = Pj - [0.0, 0.0, z_com]  # the joints in the platform frame (origin at the centre of mass)
    # --- the struts: body length L0 / 1.5 (Leg.lenght); the lower body (Leg.shape.bot) a solid
    # 25 mm cylinder over its first 20 % and a 25/17 mm tube over the rest, from the universal
    # joint; the joint spheres at the strut ends (Leg.sphere.*: steel balls of the strut radii,
    # centred on the joints)
    Ll = L0 / 1.5
    rb, rt = r_bot * 1e-3, r_top * 1e-3
    m1, I1 = cylinder(density, 0.2 * Ll, rb)
    m2, I2 = cylinder(density, 0.8 * Ll, rb, rt)
    ms_b = density * 4 / 3 * math.pi * (sph_b * 1e-3) ** 3  # 0.524 kg, at the universal joint
    ml = m1 + m2 + ms_b
    c = (m1 * 0.1 * Ll + m2 * 0.6 * Ll) / ml
    Il = I1 + I2 + 0.4 * ms_b * (sph_b * 1e-3) ** 2
    Il[1:] += m1 * (0.1 * Ll - c) ** 2 + m2 * (0.6 * Ll - c) ** 2 + ms_b * c**2
    # ASSUMPTION: the upper body is a solid rod of the top radius and length Ll, from the
    # spherical joint towards the base (the source draws it but lists no shape); its joint sphere
    # (0.165 kg) is centred on the spherical joint
    mr, Ir = cylinder(density, Ll, rt)
    ms_t = density * 4 / 3 * math.pi * (sph_t * 1e-3) ** 3
    mu = mr + ms_t
    cu = mr * Ll / 2 / mu
    Iu = Ir + 0.4 * ms_t * (sph_t * 1e-3) ** 2
    Iu[1:] += mr * (Ll / 2 - cu) ** 2 + ms_t * cu**2
    stroke = S["Leg.stroke"]  # +-10 mm: the source's own getMaxPositions / getMaxPureDisplacement
    model = StewartModel(
        base_joints=B, platform_joints=P, lower_mass=ml, lower_com=c, lower_inertia=Il,
        upper_mass=mu, upper_com=cu, upper_inertia=Iu, platform_mass=mp, platform_inertia=Ip,
        stroke=(L0 - stroke, L0 + stroke), home=[0.0, 0.0, height + z_com, 0.0, 0.0, 0.0], name="micro-hexapod",
    )  # fmt: skip
    src = (
        f"T. Dehaeze, stewart-simscape (github.com/tdehaeze/stewart-simscape) at commit {MICRO_SOURCE_COMMIT}, "
        "src/initializeMicroHexapod.m with src/initializeParameters.m (removed from the repository later): the "
        "micro-hexapod of the micro-station model of the nano active stabilisation system. Total height 350 mm; "
        "steel of 8000 kg/m^3; 26 mm plates; base joints on a 175.5 mm radius at +-9.5 deg, top joints on 118 mm "
        "at +-12.1 deg, top pairs 60 deg from the base pairs, leg i from base point i to top point i-1; "
        "joint-to-joint height 244 mm (350 mm less plates, joint spheres and supports); stroke +-10 mm "
        "(Leg.stroke = 10e-3, used as +- by the source's getMaxPositions and getMaxPureDisplacement); strut body "
        "length L0/1.5, bottom part a 25 mm cylinder bored to 17 mm over its last 80 %. Moving masses: the "
        "82-150 mm annulus of the top plate, 27-53 mm above the top joints, and the six top joint supports (17 mm "
        "cylinders 27 mm high with a 10 mm conical seat, 0.155 kg each), with the platform frame at their common "
        "centre of mass; the joint spheres of the struts (25 mm, 0.524 kg, on the lower body at the base joint; "
        "17 mm, 0.165 kg, on the upper body at the top joint). ASSUMPTIONS: the upper strut body is a 17 mm steel "
        "rod of length L0/1.5 (no shape is listed); the payload is a point mass at the platform's centre of mass. "
        "LEFT OUT: the strut's axial compliance (Leg.k.ax = 5e7 N/m, in series with the actuator; the model's "
        "legs are rigid two-body struts, as the seed paper's), and the source's spherical base joints (the model "
        "has universal joints at the base, as the paper; the struts' spin about their axes is not modelled). No "
        "actuator limits are given: the file's actuator is ideal (the realistic preset scales Table I's)."
    )
    return Machine(model, derived_gain_box(model), derived_task(model), source=src,
                   description="A small precision positioner (0.35 m tall, +-10 mm stroke) from a published model")


def rounded(m: Machine) -> Machine:
    """The derived gain box and task, rounded to 4 significant digits for the file."""
    r = lambda v: float(f"{v:.4g}")  # noqa: E731
    g = type(m.gains)(tuple(map(r, m.gains.kp_bounds)), tuple(map(r, m.gains.kd_bounds)))
    t = MachineTask(*(r(getattr(m.task, k)) for k in ("step_amplitude", "circle_radius", "max_payload", "max_amplitude", "time_scale")))
    note = (" Gain box and [task]: the rules of docs/machines.md (Table I's box scaled for dynamic similarity: Kp by the leg-space mass ratio "
            "times the inverse stroke-span ratio, Kd by the mass ratio times its square root; "
            "a step of 10 % and a circle of 1 % of the stroke span, amplitudes up to 50 %, payloads up to 2.5 x the "
            "platform; times scaled by sqrt of the stroke-span ratio to Table I's, to 2 digits), rounded to 4 digits.")
    return Machine(m.model, g, t, m.actuator, m.sensor, m.source + note, m.description)


def main() -> None:
    for m in (table1("table1"), table1("table1-literal"), rounded(mathworks()), rounded(micro_hexapod())):
        path = os.path.join(OUT, f"{m.name}.toml")
        m.to_file(path)
        back = Machine.from_file(path)
        assert back.model.to_dict() == m.model.to_dict(), m.name
        print(f"{m.name:20s} L0 {m.model.home_leg_lengths.mean():.4f} m  stroke {m.model.stroke[0]:.4f}-{m.model.stroke[1]:.4f}  "
              f"platform {m.model.platform_mass:.4g} kg  legs {m.model.lower_mass[0]:.4g}+{m.model.upper_mass[0]:.4g} kg  "
              f"Kp {m.gains.kp_bounds[0]:.3g}-{m.gains.kp_bounds[1]:.3g}  step {m.task.step_amplitude:.4g} m  "
              f"cond {m.model.home_condition_number:.3g}")


if __name__ == "__main__":
    main()
