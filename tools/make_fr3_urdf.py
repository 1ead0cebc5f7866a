"""Writes models/fr3.urdf from models/fr3_parameters.json.

The JSON is the single source of the FR3's numbers (kinematics, limits,
inertials, with their upstream sources); this script only adds what the data
file does not hold: primitive visual/collision geometry sized to the real
links, joint viscous damping, and a <transmission> per joint (without one,
Drake's URDF parser creates no actuators and ignores <limit effort>).

Run from the repository root:  python tools/make_fr3_urdf.py
"""

import json
import math
import pathlib

ROOT = pathlib.Path(__file__).resolve().parents[1]
PARAMS = ROOT / "models" / "fr3_parameters.json"
OUT = ROOT / "models" / "fr3.urdf"

# Joint viscous damping, N·m·s/rad. Franka publishes no damping; the friction
# values in franka_description are simulator placeholders. These small values
# stand in for the real joints' viscous losses so that a released arm comes to
# rest; they are an order of magnitude below the compliance controller's own
# damping and show up as a slight early stop of a very slow approach.
JOINT_DAMPING = [0.1, 0.1, 0.1, 0.1, 0.03, 0.03, 0.03]

HALF_PI = math.pi / 2
ALONG_X = (0.0, HALF_PI, 0.0)  # rotates a cylinder's axis (+z) onto x
ALONG_Y = (HALF_PI, 0.0, 0.0)  # rotates a cylinder's axis (+z) onto y
ALONG_Z = (0.0, 0.0, 0.0)

# Primitive shapes per link, in the link frame: (kind, size, xyz, rpy).
# Sizes follow the FR3's outer dimensions (housings ≈ 0.11–0.12 m across).
GEOMETRY = {
    "link0": [
        ("cylinder", (0.08, 0.14), (0.0, 0.0, 0.07), ALONG_Z),
        ("box", (0.14, 0.14, 0.10), (-0.09, 0.0, 0.05), ALONG_Z),
    ],
    "link1": [
        ("cylinder", (0.06, 0.20), (0.0, 0.0, -0.10), ALONG_Z),
        ("sphere", (0.06,), (0.0, 0.0, 0.0), ALONG_Z),
    ],
    "link2": [
        ("cylinder", (0.06, 0.12), (0.0, 0.0, 0.0), ALONG_Z),
        ("cylinder", (0.055, 0.20), (0.0, -0.10, 0.0), ALONG_Y),
    ],
    "link3": [
        ("cylinder", (0.055, 0.14), (0.0, 0.0, -0.07), ALONG_Z),
        ("cylinder", (0.05, 0.08), (0.04, 0.0, 0.0), ALONG_X),
        ("cylinder", (0.055, 0.12), (0.0825, 0.0, 0.0), ALONG_Y),
    ],
    "link4": [
        ("cylinder", (0.05, 0.09), (-0.04, 0.05, 0.0), ALONG_X),
        ("cylinder", (0.05, 0.12), (-0.0825, 0.10, 0.0), ALONG_Y),
    ],
    "link5": [
        ("cylinder", (0.05, 0.22), (0.0, 0.0, -0.15), ALONG_Z),
        ("cylinder", (0.055, 0.10), (0.0, 0.0, -0.02), ALONG_Z),
    ],
    "link6": [
        ("cylinder", (0.05, 0.10), (0.0, 0.0, 0.0), ALONG_Z),
        ("cylinder", (0.045, 0.088), (0.044, 0.0, 0.0), ALONG_X),
        ("cylinder", (0.045, 0.08), (0.088, -0.02, 0.0), ALONG_Y),
    ],
    "link7": [
        ("cylinder", (0.04, 0.12), (0.0, 0.0, 0.04), ALONG_Z),
        ("cylinder", (0.045, 0.014), (0.0, 0.0, 0.1), ALONG_Z),
    ],
}

COLORS = {"link0": "0.9 0.9 0.9 1", "link7": "0.2 0.2 0.2 1"}
DEFAULT_COLOR = "0.95 0.95 0.95 1"


def _fmt(values):
    return " ".join(repr(float(v)) for v in values)


def _shape(kind, size):
    if kind == "cylinder":
        return f'<cylinder radius="{size[0]}" length="{size[1]}"/>'
    if kind == "sphere":
        return f'<sphere radius="{size[0]}"/>'
    return f'<box size="{_fmt(size)}"/>'


def _link(link):
    name = link["name"]
    lines = [f'  <link name="fr3_{name}">']
    if link["mass"] > 0:
        inertia = link["inertia"]
        lines += [
            "    <inertial>",
            f'      <origin xyz="{_fmt(link["com_xyz"])}" '
            f'rpy="{_fmt(link["com_rpy"])}"/>',
            f'      <mass value="{link["mass"]!r}"/>',
            "      <inertia "
            + " ".join(f'{k}="{inertia[k]!r}"'
                       for k in ("ixx", "ixy", "ixz", "iyy", "iyz", "izz"))
            + "/>",
            "    </inertial>",
        ]
    color = COLORS.get(name, DEFAULT_COLOR)
    for i, (kind, size, xyz, rpy) in enumerate(GEOMETRY.get(name, [])):
        origin = f'<origin xyz="{_fmt(xyz)}" rpy="{_fmt(rpy)}"/>'
        shape = _shape(kind, size)
        lines += [
            f'    <visual name="{name}_visual{i}">',
            f"      {origin}",
            f"      <geometry>{shape}</geometry>",
            f'      <material name="fr3_{name}_color"><color rgba="{color}"/>'
            "</material>",
            "    </visual>",
            f'    <collision name="{name}_collision{i}">',
            f"      {origin}",
            f"      <geometry>{shape}</geometry>",
            "    </collision>",
        ]
    lines.append("  </link>")
    return "\n".join(lines)


def _joint(joint, damping):
    name = joint["name"]
    lines = [
        f'  <joint name="fr3_{name}" type="{joint["type"]}">',
        f'    <parent link="fr3_{joint["parent"]}"/>',
        f'    <child link="fr3_{joint["child"]}"/>',
        f'    <origin xyz="{_fmt(joint["origin_xyz"])}" '
        f'rpy="{_fmt(joint["origin_rpy"])}"/>',
    ]
    if joint["type"] == "revolute":
        lines += [
            f'    <axis xyz="{_fmt(joint["axis"])}"/>',
            f'    <limit lower="{joint["lower"]!r}" upper="{joint["upper"]!r}" '
            f'velocity="{joint["velocity"]!r}" effort="{joint["effort"]!r}"/>',
            f'    <dynamics damping="{damping!r}" friction="0.0"/>',
        ]
    lines.append("  </joint>")
    if joint["type"] == "revolute":
        lines += [
            f'  <transmission name="fr3_{name}_transmission">',
            "    <type>transmission_interface/SimpleTransmission</type>",
            f'    <joint name="fr3_{name}">',
            "      <hardwareInterface>hardware_interface/EffortJointInterface"
            "</hardwareInterface>",
            "    </joint>",
            f'    <actuator name="fr3_{name}_motor">',
            "      <mechanicalReduction>1</mechanicalReduction>",
            "    </actuator>",
            "  </transmission>",
        ]
    return "\n".join(lines)


def main():
    params = json.loads(PARAMS.read_text())
    revolute = iter(JOINT_DAMPING)
    parts = [
        '<?xml version="1.0"?>',
        "<!-- Franka Research 3 arm (franka_description variant 'fr3').",
        "     GENERATED by tools/make_fr3_urdf.py from models/fr3_parameters.json;",
        "     edit those, not this file. Kinematics, limits and inertials are",
        "     franka_description 1.0.1 (commit 566ba44a); geometry is primitive",
        "     shapes; joint damping is a documented placeholder (see the script).",
        "-->",
        '<robot name="fr3" xmlns:drake="http://drake.mit.edu">',
    ]
    parts += [_link(link) for link in params["links"]]
    for joint in params["joints"]:
        damping = next(revolute) if joint["type"] == "revolute" else 0.0
        parts.append(_joint(joint, damping))
    # The primitives of neighbouring links overlap at the joints; the arm's
    # self-collision is not modelled, only contact with the environment.
    parts.append('  <drake:collision_filter_group name="fr3_arm">')
    parts += [f'    <drake:member link="fr3_{link["name"]}"/>'
              for link in params["links"]]
    parts.append('    <drake:ignored_collision_filter_group name="fr3_arm"/>')
    parts.append("  </drake:collision_filter_group>")
    parts.append("</robot>\n")
    OUT.write_text("\n".join(parts))
    print(f"wrote {OUT}")


if __name__ == "__main__":
    main()
