"""Writes ``four_link.urdf`` beside this file: a planar, doubly redundant four-link arm whose links are
shorter and unequal (0.45, 0.40, 0.35, 0.25 m; 1.45 m of reach), for the brute force
(benchmarks/brute_force.py) on an arm that is neither catalogued nor shaped like the three-link.

Each link is a solid aluminium-like cylinder along its x axis carrying the next joint's motor at its far
end (a cylinder about z), or on the last link a tool flange; its <inertial> is that composite about its
centre of mass (parallel-axis theorem), as urdf/three_link.urdf is made. The efforts (150, 90, 40, 12 N·m)
are about twice what holding the arm outstretched in a vertical plane takes (64, 27, 8.7, 1.6 N·m);
the joints stop at ±3.05 rad, short of a full turn.

    python benchmarks/data/four_link_urdf.py
"""

from __future__ import annotations

import pathlib

import numpy as np

#: (length [m], tube mass [kg], tube radius [m], end mass [kg], end radius [m], end height [m], effort [N m],
#: velocity [rad/s]) per link; the end is the next joint's motor, or the flange on the last link.
LINKS = (
    (0.45, 2.5, 0.040, 1.5, 0.050, 0.09, 150.0, 2.094),
    (0.40, 1.8, 0.035, 1.0, 0.045, 0.08, 90.0, 3.142),
    (0.35, 1.2, 0.030, 0.6, 0.035, 0.07, 40.0, 3.142),
    (0.25, 0.6, 0.025, 0.2, 0.035, 0.03, 12.0, 3.142),
)
LIMIT = 3.05  # [rad] each joint's travel either way


def _inertial(length: float, m_t: float, r_t: float, m_e: float, r_e: float, h_e: float) -> tuple[float, float,
                                                                                                    np.ndarray]:
    """(mass, centre of mass on x, inertia diagonal about it) of the tube plus its end cylinder."""
    mass = m_t + m_e
    c = (m_t * 0.5 * length + m_e * length) / mass
    tube = np.array([0.5 * m_t * r_t**2, m_t * (3 * r_t**2 + length**2) / 12, m_t * (3 * r_t**2 + length**2) / 12])
    end = np.array([m_e * (3 * r_e**2 + h_e**2) / 12, m_e * (3 * r_e**2 + h_e**2) / 12, 0.5 * m_e * r_e**2])
    shift = np.array([0.0, 1.0, 1.0])  # offsets along x move iyy and izz only
    inertia = tube + m_t * (0.5 * length - c) ** 2 * shift + end + m_e * (length - c) ** 2 * shift
    return mass, c, inertia


def urdf() -> str:
    parts = ['<?xml version="1.0"?>',
             "<!-- Written by benchmarks/data/four_link_urdf.py (its docstring says what the arm is). -->",
             '<robot name="smrac_four_link">', '  <link name="base_link"/>']
    parent = "base_link"
    offset = 0.0
    for k, (length, m_t, r_t, m_e, r_e, h_e, effort, velocity) in enumerate(LINKS, start=1):
        mass, c, (ixx, iyy, izz) = _inertial(length, m_t, r_t, m_e, r_e, h_e)
        parts += [
            f'  <joint name="joint{k}" type="revolute">',
            f'    <parent link="{parent}"/>', f'    <child link="link{k}"/>',
            f'    <origin xyz="{offset:g} 0 0" rpy="0 0 0"/>', '    <axis xyz="0 0 1"/>',
            f'    <limit lower="{-LIMIT}" upper="{LIMIT}" effort="{effort:g}" velocity="{velocity:g}"/>',
            "  </joint>",
            f'  <link name="link{k}">', "    <inertial>",
            f'      <origin xyz="{c:.6f} 0 0" rpy="0 0 0"/>', f'      <mass value="{mass:g}"/>',
            f'      <inertia ixx="{ixx:.6f}" ixy="0" ixz="0" iyy="{iyy:.6f}" iyz="0" izz="{izz:.6f}"/>',
            "    </inertial>",
            "    <visual>",
            f'      <origin xyz="{0.5 * length:g} 0 0" rpy="0 1.5707963267948966 0"/>',
            f'      <geometry><cylinder radius="{r_t:g}" length="{length:g}"/></geometry>',
            "    </visual>",
            "  </link>",
        ]
        parent, offset = f"link{k}", length
    parts += ['  <joint name="ee_joint" type="fixed">', f'    <parent link="{parent}"/>',
              '    <child link="ee_link"/>', f'    <origin xyz="{offset:g} 0 0" rpy="0 0 0"/>', "  </joint>",
              '  <link name="ee_link"/>', "</robot>", ""]
    return "\n".join(parts)


if __name__ == "__main__":
    out = pathlib.Path(__file__).resolve().parent / "four_link.urdf"
    out.write_text(urdf(), encoding="utf-8")
    print(f"wrote {out}")
