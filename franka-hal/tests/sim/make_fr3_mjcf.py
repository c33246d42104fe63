#!/usr/bin/env python3
"""Writes the offline MuJoCo model franka-sim needs (its FR3_MJCF), from the URDF it ships.

franka-sim fetches its FR3 model through `robot_descriptions` at run time, which clones a
repository and fails without internet. This builds an equivalent model offline: the
package's own `models/fr3.urdf` without `<visual>`/`<collision>` elements (no meshes, so no
contacts and no self-collision reflex), compiled by MuJoCo with the joint armature, damping
and friction loss of the Menagerie model.

Usage: python make_fr3_mjcf.py OUT.xml   (run with the venv's python that has franka-sim)
"""

import pathlib
import sys
import tempfile
import xml.etree.ElementTree as ET

import franka_sim
import mujoco

ARMATURE = 0.195
DAMPING = 0.003
FRICTIONLOSS = 0.2


def main() -> int:
    if len(sys.argv) != 2:
        print(__doc__, file=sys.stderr)
        return 2
    out = pathlib.Path(sys.argv[1])
    urdf = pathlib.Path(franka_sim.__file__).parent / "models" / "fr3.urdf"
    root = ET.parse(urdf).getroot()
    for link in root.iter("link"):
        for tag in ("visual", "collision"):
            for el in link.findall(tag):
                link.remove(el)
    mj = ET.SubElement(root, "mujoco")
    ET.SubElement(mj, "compiler", fusestatic="false", angle="radian")
    with tempfile.TemporaryDirectory() as tmp:
        stripped = pathlib.Path(tmp) / "fr3.urdf"
        ET.ElementTree(root).write(stripped)
        spec = mujoco.MjSpec.from_file(str(stripped))
    for joint in spec.joints:
        joint.armature = ARMATURE
        joint.damping = DAMPING
        joint.frictionloss = FRICTIONLOSS
    spec.compile()
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(spec.to_xml())
    print(f"wrote {out} ({len(spec.joints)} joints)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
