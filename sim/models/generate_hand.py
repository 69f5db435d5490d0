#!/usr/bin/python3
"""One source for the shipped dexterous hand: writes hand16/hand16.{urdf,xml,toml} and the hand
mounted on arm7 (arm7_hand16/arm7_hand16.{urdf,xml}).

hand16 is a four-finger hand (index, middle, ring and an opposable thumb; no little finger) of
16 joints, 13 of them independent: each finger's DIP follows its PIP (URDF <mimic>, MJCF joint
equality), as in tendon-coupled hands. It is about 1.2x a medium human hand, and its thumb
sits further out and more sideways than a human's: the morphology differs on purpose, since
that is what retargeting has to bridge.

Frames: the palm frame has z along the fingers, x out of the palm (fingers flex toward +x) and
y toward the thumb (a right hand). Every joint origin is a pure translation except the thumb's
CMC, which is tilted by THUMB_TILT about x; axes are given in the joint frame, identically in
both files.

Geometry is primitive. Phalanges are capsules: MJCF has them; URDF has none, so each is written
as a cylinder plus a sphere at each end (tether::HandModel reads that trio back as one capsule).
The palm is a box. Which link pairs may touch is one list (ALLOWED_CONTACT below, written as
MJCF <exclude> and as hand16.toml's allowed_contact) so MuJoCo's contacts and the retargeter's
FCL self-collision check agree.
"""
import math
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import generate_robots as gr  # noqa: E402  (fmt, vec, quat_from_rpy, the arm tables)

fmt, vec = gr.fmt, gr.vec

NAME = "hand16"
DENSITY = 1100.0  # kg/m^3 (plastic links)
PALM = dict(size=(0.03, 0.09, 0.10), mass=0.35)  # x thickness, y width, z length; from the wrist (z=0) up
FINGER_RADIUS = 0.009
THUMB_RADIUS = 0.0095
THUMB_TILT = math.radians(45)  # thumb rest direction: 45 deg from the palm's z toward +y

# Fingers: name, knuckle position in the palm frame, phalanx lengths (proximal, middle, distal).
FINGERS = [
    ("index", (0.0, 0.030, 0.105), (0.050, 0.035, 0.028)),
    ("middle", (0.0, 0.000, 0.110), (0.052, 0.036, 0.028)),
    ("ring", (0.0, -0.030, 0.105), (0.050, 0.035, 0.028)),
]
# name, lower, upper, velocity rad/s, effort N m (the same for the three fingers)
FINGER_JOINTS = [("abd", -0.35, 0.35), ("mcp", -0.15, 1.60), ("pip", 0.0, 1.75), ("dip", 0.0, 1.40)]
DIP_FROM_PIP = 0.8  # dip = 0.8 * pip (the coupling)
THUMB_BASE = (0.012, 0.032, 0.030)
THUMB_LENGTHS = (0.045, 0.036, 0.030)  # metacarpal, proximal, distal
THUMB_JOINTS = [("rot", 0.0, 1.75), ("cmc", -0.25, 1.20), ("mcp", -0.20, 1.30), ("ip", -0.10, 1.50)]
VELOCITY, EFFORT = 6.0, 3.0

# Link pairs that touch by construction (a phalanx root sits in the palm's edge): never checked.
# Pairs within one finger are serial neighbours and are never checked either (the hand model's
# rule); every other pair, the palm against middle and distal phalanges included, is.
ALLOWED_CONTACT = [("palm", f + "_proximal") for f, _, _ in FINGERS] + [("palm", "thumb_metacarpal"), ("palm", "thumb_proximal")]


def link(n):
    return NAME + "_" + n if n == "palm" else n


def capsule_mass(r, l):
    return DENSITY * (math.pi * r * r * l + 4.0 / 3.0 * math.pi * r ** 3)


def capsule_inertia(m, r, l):
    ixx = m * (3 * r * r + l * l) / 12.0 + m * r * r * 0.25
    return ixx, ixx, 0.5 * m * r * r


def chains():
    """Every finger as a list of (joint, axis, origin, rpy, lower, upper, mimic, child link, capsule length, radius)."""
    out = []
    for f, knuckle, lengths in FINGERS:
        lo = {n: (a, b) for n, a, b in FINGER_JOINTS}
        c = [(f + "_abd", (-1, 0, 0), knuckle, (0, 0, 0), *lo["abd"], None, f + "_knuckle", 0.0, 0.0),
             (f + "_mcp", (0, 1, 0), (0, 0, 0), (0, 0, 0), *lo["mcp"], None, f + "_proximal", lengths[0], FINGER_RADIUS),
             (f + "_pip", (0, 1, 0), (0, 0, lengths[0]), (0, 0, 0), *lo["pip"], None, f + "_middle", lengths[1], FINGER_RADIUS),
             (f + "_dip", (0, 1, 0), (0, 0, lengths[1]), (0, 0, 0), *lo["dip"], (f + "_pip", DIP_FROM_PIP), f + "_distal", lengths[2], FINGER_RADIUS)]
        out.append((f, c, (0, 0, lengths[2])))
    lo = {n: (a, b) for n, a, b in THUMB_JOINTS}
    t = THUMB_LENGTHS
    c = [("thumb_rot", (0, 0, -1), THUMB_BASE, (0, 0, 0), *lo["rot"], None, "thumb_base", 0.0, 0.0),
         ("thumb_cmc", (0, 1, 0), (0, 0, 0), (-THUMB_TILT, 0, 0), *lo["cmc"], None, "thumb_metacarpal", t[0], THUMB_RADIUS),
         ("thumb_mcp", (0, 1, 0), (0, 0, t[0]), (0, 0, 0), *lo["mcp"], None, "thumb_proximal", t[1], THUMB_RADIUS),
         ("thumb_ip", (0, 1, 0), (0, 0, t[1]), (0, 0, 0), *lo["ip"], None, "thumb_distal", t[2], THUMB_RADIUS)]
    out.insert(0, ("thumb", c, (0, 0, t[2])))
    return out


def urdf_hand(parent, origin, rpy):
    px, py, pz = PALM["size"]
    m = PALM["mass"]
    out = ['  <joint name="%s_mount" type="fixed"><parent link="%s"/><child link="%s"/>' % (NAME, parent, link("palm")),
           '    <origin xyz="%s" rpy="%s"/></joint>' % (vec(origin), vec(rpy))] if parent else []
    out += ['  <link name="%s">' % link("palm"),
            '    <inertial><origin xyz="0 0 %s"/><mass value="%s"/><inertia ixx="%s" ixy="0" ixz="0" iyy="%s" iyz="0" izz="%s"/></inertial>'
            % (fmt(pz / 2), fmt(m), fmt(m * (py * py + pz * pz) / 12), fmt(m * (px * px + pz * pz) / 12), fmt(m * (px * px + py * py) / 12)),
            '    <visual><origin xyz="0 0 %s"/><geometry><box size="%s %s %s"/></geometry></visual>' % (fmt(pz / 2), fmt(px), fmt(py), fmt(pz)),
            '    <collision><origin xyz="0 0 %s"/><geometry><box size="%s %s %s"/></geometry></collision>' % (fmt(pz / 2), fmt(px), fmt(py), fmt(pz)),
            '  </link>']
    for f, chain, tip in chains():
        par = link("palm")
        for (jn, axis, o, jrpy, lo, hi, mimic, child, length, r) in chain:
            out += ['  <joint name="%s" type="revolute"><parent link="%s"/><child link="%s"/>' % (jn, par, child),
                    '    <origin xyz="%s" rpy="%s"/><axis xyz="%s"/>' % (vec(o), vec(jrpy), vec(axis)),
                    '    <limit lower="%s" upper="%s" velocity="%s" effort="%s"/>' % (fmt(lo), fmt(hi), fmt(VELOCITY), fmt(EFFORT))]
            if mimic:
                out.append('    <mimic joint="%s" multiplier="%s" offset="0"/>' % (mimic[0], fmt(mimic[1])))
            out.append('  </joint>')
            out.append('  <link name="%s">' % child)
            if length > 0:
                mass = capsule_mass(r, length)
                ixx, iyy, izz = capsule_inertia(mass, r, length)
                out += ['    <inertial><origin xyz="0 0 %s"/><mass value="%s"/><inertia ixx="%s" ixy="0" ixz="0" iyy="%s" iyz="0" izz="%s"/></inertial>'
                        % (fmt(length / 2), fmt(mass), fmt(ixx), fmt(iyy), fmt(izz)),
                        '    <visual><origin xyz="0 0 %s"/><geometry><cylinder radius="%s" length="%s"/></geometry></visual>' % (fmt(length / 2), fmt(r), fmt(length))]
                # The capsule, as URDF can say it: its cylinder and its two end spheres.
                out += ['    <collision><origin xyz="0 0 %s"/><geometry><cylinder radius="%s" length="%s"/></geometry></collision>' % (fmt(length / 2), fmt(r), fmt(length)),
                        '    <collision><origin xyz="0 0 0"/><geometry><sphere radius="%s"/></geometry></collision>' % fmt(r),
                        '    <collision><origin xyz="0 0 %s"/><geometry><sphere radius="%s"/></geometry></collision>' % (fmt(length), fmt(r))]
            else:
                out.append('    <inertial><mass value="0.005"/><inertia ixx="1e-7" ixy="0" ixz="0" iyy="1e-7" iyz="0" izz="1e-7"/></inertial>')
            out.append('  </link>')
            par = child
        out += ['  <joint name="%s_tip_joint" type="fixed"><parent link="%s"/><child link="%s_tip"/>' % (f, par, f),
                '    <origin xyz="%s" rpy="0 0 0"/></joint>' % vec(tip),
                '  <link name="%s_tip"/>' % f]
    return out


def mjcf_hand(indent, pos, quat):
    """The hand's body tree (the palm body and everything below it)."""
    px, py, pz = PALM["size"]
    m = PALM["mass"]
    out = [indent + '<body name="%s" pos="%s" quat="%s">' % (link("palm"), vec(pos), vec(quat)),
           indent + '  <inertial pos="0 0 %s" mass="%s" diaginertia="%s %s %s"/>'
           % (fmt(pz / 2), fmt(m), fmt(m * (py * py + pz * pz) / 12), fmt(m * (px * px + pz * pz) / 12), fmt(m * (px * px + py * py) / 12)),
           indent + '  <geom name="palm_geom" class="hand" type="box" size="%s %s %s" pos="0 0 %s" rgba="0.25 0.25 0.3 1"/>'
           % (fmt(px / 2), fmt(py / 2), fmt(pz / 2), fmt(pz / 2))]
    for f, chain, tip in chains():
        ind = indent + "  "
        closers = []
        for (jn, axis, o, jrpy, lo, hi, mimic, child, length, r) in chain:
            q = gr.quat_from_rpy(*jrpy)
            out.append(ind + '<body name="%s" pos="%s" quat="%s">' % (child, vec(o), vec(q)))
            out.append(ind + '  <joint name="%s" class="hand" axis="%s" range="%s %s"/>' % (jn, vec(axis), fmt(lo), fmt(hi)))
            if length > 0:
                mass = capsule_mass(r, length)
                ixx, iyy, izz = capsule_inertia(mass, r, length)
                out += [ind + '  <inertial pos="0 0 %s" mass="%s" diaginertia="%s %s %s"/>' % (fmt(length / 2), fmt(mass), fmt(ixx), fmt(iyy), fmt(izz)),
                        ind + '  <geom name="%s_geom" class="hand" type="capsule" size="%s" fromto="0 0 0 0 0 %s"/>' % (child, fmt(r), fmt(length))]
            else:
                out.append(ind + '  <inertial pos="0 0 0" mass="0.005" diaginertia="1e-7 1e-7 1e-7"/>')
            closers.append(ind + '</body>')
            ind += "  "
        out.append(ind + '<site name="%s_tip" pos="%s" size="0.004" rgba="1 0.3 0.1 1"/>' % (f, vec(tip)))
        out += list(reversed(closers))
    out.append(indent + '</body>')
    return out


def mjcf_hand_defaults():
    return ['    <default class="hand">',
            '      <joint damping="0.15" armature="0.001"/>',  # damping ratio about 0.5 at kp 20
            '      <geom contype="2" conaffinity="2" group="1" rgba="0.8 0.8 0.85 1" condim="3"/>',
            '      <position kp="20" forcerange="-%s %s"/>' % (fmt(EFFORT), fmt(EFFORT)),
            '    </default>']


def mjcf_hand_tail():
    """<contact>, <equality> and <actuator> entries of the hand."""
    out = ['  <contact>']
    out += ['    <exclude body1="%s" body2="%s"/>' % (link(a), link(b)) for a, b in ALLOWED_CONTACT]
    # Serial neighbours two apart (a knuckle body sits between palm and proximal) are excluded too.
    for f, chain, tip in chains():
        bodies = [link("palm")] + [c[7] for c in chain]
        for i in range(len(bodies)):
            for j in range(i + 2, len(bodies)):
                if (bodies[i], bodies[j]) not in [(link(a), link(b)) for a, b in ALLOWED_CONTACT]:
                    out.append('    <exclude body1="%s" body2="%s"/>' % (bodies[i], bodies[j]))
    out += ['  </contact>', '  <equality>']
    for f, chain, tip in chains():
        for c in chain:
            if c[6]:
                out.append('    <joint name="%s_coupling" joint1="%s" joint2="%s" polycoef="0 %s 0 0 0"/>' % (c[0], c[0], c[6][0], fmt(c[6][1])))
    out += ['  </equality>', '  <actuator>']
    for f, chain, tip in chains():
        for c in chain:
            if not c[6]:
                out.append('    <position name="%s_act" class="hand" joint="%s" ctrlrange="%s %s"/>' % (c[0], c[0], fmt(c[4]), fmt(c[5])))
    out.append('  </actuator>')
    return out


def hand_urdf():
    return "\n".join(['<?xml version="1.0"?>',
                      '<!-- Generated by sim/models/generate_hand.py: edit that, not this. -->',
                      '<robot name="%s">' % NAME] + urdf_hand(None, None, None) + ['</robot>', ''])


def look_at(pos, target):
    """MJCF xyaxes of a camera at pos looking at target, z up."""
    f = [t - p for p, t in zip(pos, target)]
    n = math.sqrt(sum(c * c for c in f))
    f = [c / n for c in f]
    right = [f[1], -f[0], 0.0]  # f x (0, 0, 1)
    n = math.sqrt(sum(c * c for c in right))
    right = [c / n for c in right]
    up = [right[1] * f[2] - right[2] * f[1], right[2] * f[0] - right[0] * f[2], right[0] * f[1] - right[1] * f[0]]
    return right + up


def hand_mjcf():
    cam = look_at((0.26, 0.18, 0.17), (0.02, 0.03, 0.10))
    return "\n".join(['<!-- Generated by sim/models/generate_hand.py: edit that, not this. -->',
                      '<!-- The hand alone, palm fixed in the world (palm frame = world frame). Names match %s.urdf. -->' % NAME,
                      '<mujoco model="%s">' % NAME,
                      '  <compiler angle="radian" autolimits="true"/>',
                      '  <option timestep="0.001" gravity="0 0 0"/>',
                      '  <visual><global offwidth="640" offheight="480"/></visual>',
                      '  <default>'] + mjcf_hand_defaults() + ['  </default>', '  <worldbody>',
                      '    <light name="top" pos="0.3 0 0.5" dir="-0.5 0 -1" directional="true"/>',
                      # From the palm side, the thumb toward the viewer: where the pinches are seen.
                      '    <camera name="front" pos="0.26 0.18 0.17" xyaxes="%s" fovy="42"/>' % vec(cam)] +
                     mjcf_hand("    ", (0, 0, 0), (1, 0, 0, 0)) + ['  </worldbody>'] + mjcf_hand_tail() + ['</mujoco>', ''])


def hand_toml():
    lines = ["# Generated by sim/models/generate_hand.py: edit that, not this.",
             "# What tether-retarget needs to know about %s beyond its URDF (which has the joints, limits," % NAME,
             "# mimic couplings and collision capsules).",
             "[hand]",
             'name = "%s"' % NAME,
             'urdf = "%s.urdf"            # relative to this file' % NAME,
             'mjcf = "%s.xml"' % NAME,
             'palm_link = "%s"' % link("palm"),
             "# Link pairs that touch by construction: never checked for self-collision (also MJCF <exclude>).",
             "allowed_contact = [%s]" % ", ".join('["%s", "%s"]' % (link(a), link(b)) for a, b in ALLOWED_CONTACT),
             "# The palm frame's reference points (the knuckles), for the scale between a human and this hand.",
             "knuckle_index = [%s]" % ", ".join(fmt(c) for c in FINGERS[0][1]),
             "knuckle_middle = [%s]" % ", ".join(fmt(c) for c in FINGERS[1][1]),
             "knuckle_ring = [%s]" % ", ".join(fmt(c) for c in FINGERS[2][1]),
             ""]
    for f, chain, tip in chains():
        lines += ["[[finger]]",
                  'name = "%s"            # the human finger it is driven by' % f,
                  'tip_link = "%s_tip"' % f,
                  "joints = [%s]" % ", ".join('"%s"' % c[0] for c in chain),
                  ""]
    return "\n".join(lines)


def arm_with_hand(arm_name):
    """arm7 with hand16 on its flange instead of the parallel gripper."""
    arm = gr.ARMS[arm_name]
    urdf_lines = gr.urdf(arm_name, arm).split("\n")
    cut = next(i for i, l in enumerate(urdf_lines) if 'name="flange_joint"' in l)
    name = "%s_%s" % (arm_name, NAME)
    head = urdf_lines[:cut]
    head[1] = '<!-- Generated by sim/models/generate_hand.py: edit that, not this. %s with %s on its flange. -->' % (arm_name, NAME)
    head[2] = '<robot name="%s">' % name
    parent = "link%d" % len(arm["joints"])
    urdf = "\n".join(head + urdf_hand(parent, arm["flange"], arm.get("flange_rpy", (0, 0, 0))) + ['</robot>', ''])

    mj = gr.mjcf(arm_name, arm).split("\n")
    start = next(i for i, l in enumerate(mj) if '<body name="hand"' in l)
    indent = mj[start][:len(mj[start]) - len(mj[start].lstrip())]
    end = next(i for i in range(start + 1, len(mj)) if mj[i] == indent + '</body>')
    fq = gr.quat_from_rpy(*arm.get("flange_rpy", (0, 0, 0)))
    body = mjcf_hand(indent, arm["flange"], fq)
    out = mj[:start] + body + mj[end + 1:]
    out[0] = '<!-- Generated by sim/models/generate_hand.py: edit that, not this. -->'
    out[1] = '<!-- %s with %s on its flange. Joint names match %s.urdf. -->' % (arm_name, NAME, name)
    out[2] = '<mujoco model="%s">' % name
    d = out.index('  </default>')
    out[d:d] = mjcf_hand_defaults()
    # Drop the gripper's equality and actuator; add the hand's.
    eq = out.index('  <equality>')
    act_end = out.index('  </actuator>')
    arm_acts = [l for l in out[eq:act_end] if '<position name="joint' in l]
    tail = mjcf_hand_tail()
    a = tail.index('  <actuator>')
    out = out[:eq] + tail[:a + 1] + arm_acts + tail[a + 1:] + out[act_end + 1:]
    return name, urdf, "\n".join(out)


def outputs():
    here = os.path.dirname(os.path.abspath(__file__))
    yield os.path.join(here, NAME, NAME + ".urdf"), hand_urdf()
    yield os.path.join(here, NAME, NAME + ".xml"), hand_mjcf()
    yield os.path.join(here, NAME, NAME + ".toml"), hand_toml()
    name, u, m = arm_with_hand("arm7")
    yield os.path.join(here, name, name + ".urdf"), u
    yield os.path.join(here, name, name + ".xml"), m


def main():
    return gr.write_or_check(outputs(), "generate_hand", "--check" in sys.argv[1:])


if __name__ == "__main__":
    sys.exit(main())
