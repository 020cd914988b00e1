"""
The patient model as a 3D scene: the plant's URDF with shapes to see, and its joint transforms.

No rclpy: the live view (fes_bringup.live_view) turns joint angles into the transform of every
URDF joint with these functions. Any URDF of revolute and fixed joints with ``origin`` and
``axis`` works: revolute joints turn about their axis, prismatic ones (the plant's pelvis
position) slide along it.
"""

import dataclasses
import math
from typing import Dict, List, Mapping, Sequence, Tuple
import xml.etree.ElementTree as ElementTree

Vector = Tuple[float, float, float]
Quaternion = Tuple[float, float, float, float]   # x, y, z, w

# The frame the model's root link is placed in (feet on the ground at the origin).
WORLD_FRAME = 'world'
# Shapes added for display only (the plant's URDF has inertias, no geometry), m.
LIMB_RADIUS_M = 0.04
LEAF_RADIUS_M = 0.1


@dataclasses.dataclass(frozen=True)
class Joint:
    """One URDF joint: parent and child link, origin and (for a revolute joint) its axis."""

    name: str
    kind: str
    parent: str
    child: str
    xyz: Vector
    rpy: Vector
    axis: Vector


def _vector(text: str) -> Vector:
    x, y, z = (float(value) for value in text.split())
    return (x, y, z)


def parse_joints(urdf: str) -> List[Joint]:
    """Return the joints of ``urdf`` in document order (parents before children in ours)."""
    root = ElementTree.fromstring(urdf)
    joints = []
    for element in root.iter('joint'):
        origin = element.find('origin')
        axis = element.find('axis')
        joints.append(Joint(
            name=element.get('name'), kind=element.get('type'),
            parent=element.find('parent').get('link'), child=element.find('child').get('link'),
            xyz=_vector(origin.get('xyz', '0 0 0')) if origin is not None else (0.0, 0.0, 0.0),
            rpy=_vector(origin.get('rpy', '0 0 0')) if origin is not None else (0.0, 0.0, 0.0),
            axis=_vector(axis.get('xyz')) if axis is not None else (1.0, 0.0, 0.0)))
    return joints


def root_link(urdf: str) -> str:
    """Return the link that is no joint's child."""
    root = ElementTree.fromstring(urdf)
    children = {joint.child for joint in parse_joints(urdf)}
    return next(link.get('name') for link in root.iter('link') if link.get('name') not in children)


def with_visuals(urdf: str) -> str:
    """
    Return ``urdf`` with a shape in every link, so that a viewer draws the body.

    A link gets a cylinder from its origin to each child joint away from it; a link without one
    (the head, a massless slider of the pelvis) a sphere at its centre of mass.
    """
    root = ElementTree.fromstring(urdf)
    joints = parse_joints(urdf)
    for link in root.iter('link'):
        name = link.get('name')
        ends = [joint.xyz for joint in joints
                if joint.parent == name and any(c != 0.0 for c in joint.xyz)]
        for end in ends:
            length = math.sqrt(sum(c * c for c in end))
            middle = tuple(0.5 * c for c in end)
            roll, pitch = _cylinder_tilt(end)
            visual = ElementTree.SubElement(link, 'visual')
            ElementTree.SubElement(visual, 'origin', xyz=' '.join(f'{c:.6g}' for c in middle),
                                   rpy=f'{roll:.6g} {pitch:.6g} 0')
            geometry = ElementTree.SubElement(visual, 'geometry')
            ElementTree.SubElement(geometry, 'cylinder', radius=f'{LIMB_RADIUS_M:g}',
                                   length=f'{length:.6g}')
        if not ends:
            inertial = link.find('inertial/origin')
            centre = inertial.get('xyz') if inertial is not None else '0 0 0'
            visual = ElementTree.SubElement(link, 'visual')
            ElementTree.SubElement(visual, 'origin', xyz=centre, rpy='0 0 0')
            geometry = ElementTree.SubElement(visual, 'geometry')
            ElementTree.SubElement(geometry, 'sphere', radius=f'{LEAF_RADIUS_M:g}')
    return ElementTree.tostring(root, encoding='unicode')


def _cylinder_tilt(direction: Vector) -> Tuple[float, float]:
    """Return roll and pitch that turn a URDF cylinder (along z) onto ``direction``."""
    # R = Ry(pitch) Rx(roll) takes z to (cos roll sin pitch, -sin roll, cos roll cos pitch).
    x, y, z = direction
    return math.atan2(-y, math.hypot(x, z)), math.atan2(x, z)


# --- rigid transforms as (translation, unit quaternion x, y, z, w) ----------------------------

def quaternion_about(axis: Vector, angle_rad: float) -> Quaternion:
    """Return the rotation by ``angle_rad`` about the unit vector ``axis``."""
    norm = math.sqrt(sum(c * c for c in axis)) or 1.0
    s = math.sin(0.5 * angle_rad) / norm
    return (axis[0] * s, axis[1] * s, axis[2] * s, math.cos(0.5 * angle_rad))


def quaternion_rpy(rpy: Vector) -> Quaternion:
    """Return the URDF fixed-axis roll, pitch, yaw rotation (yaw * pitch * roll)."""
    roll, pitch, yaw = rpy
    rotation = quaternion_about((1.0, 0.0, 0.0), roll)
    rotation = multiply(quaternion_about((0.0, 1.0, 0.0), pitch), rotation)
    return multiply(quaternion_about((0.0, 0.0, 1.0), yaw), rotation)


def multiply(a: Quaternion, b: Quaternion) -> Quaternion:
    """Return the rotation ``a`` after ``b``."""
    ax, ay, az, aw = a
    bx, by, bz, bw = b
    return (aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
            aw * bw - ax * bx - ay * by - az * bz)


def rotate(q: Quaternion, v: Vector) -> Vector:
    """Return ``v`` rotated by ``q``."""
    x, y, z, _ = multiply(multiply(q, (v[0], v[1], v[2], 0.0)), (-q[0], -q[1], -q[2], q[3]))
    return (x, y, z)


@dataclasses.dataclass(frozen=True)
class Transform:
    """The pose of ``child`` in ``parent``: what a tf / foxglove.FrameTransform carries."""

    parent: str
    child: str
    translation: Vector
    rotation: Quaternion


def joint_angle(joint: str, angles: Mapping[str, float]) -> float:
    """
    Return the angle of URDF joint ``joint`` from JointState ``angles``.

    A joint found by its own name takes that value; a joint of a model whose legs are lumped
    (``knee``) takes the left side's (``knee_left``: both sides are equal there). A joint with
    no sensor (the neck) stays at zero.
    """
    if joint in angles:
        return float(angles[joint])
    for side in ('left', 'right'):
        if f'{joint}_{side}' in angles:
            return float(angles[f'{joint}_{side}'])
    return 0.0


def joint_transforms(joints: Sequence[Joint], angles: Mapping[str, float]) -> List[Transform]:
    """Return the transform of every joint (parent link -> child link) at ``angles`` (rad)."""
    transforms = []
    for joint in joints:
        rotation = quaternion_rpy(joint.rpy)
        translation = joint.xyz
        if joint.kind in ('revolute', 'continuous'):
            rotation = multiply(rotation, quaternion_about(joint.axis,
                                                           joint_angle(joint.name, angles)))
        elif joint.kind == 'prismatic':
            # The slide is along the axis in the joint frame, i.e. after the origin's rotation.
            norm = math.sqrt(sum(c * c for c in joint.axis)) or 1.0
            slide = joint_angle(joint.name, angles) / norm
            offset = rotate(rotation, tuple(slide * c for c in joint.axis))
            translation = tuple(a + b for a, b in zip(joint.xyz, offset))
        transforms.append(Transform(joint.parent, joint.child, translation, rotation))
    return transforms


def world_poses(root: str, transforms: Sequence[Transform]) -> Dict[str, Transform]:
    """Compose ``transforms`` into the pose of every link in the root link's frame."""
    poses = {root: Transform(root, root, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 1.0))}
    pending = list(transforms)
    while pending:
        ready = [t for t in pending if t.parent in poses]
        if not ready:
            raise ValueError(f'links not connected to {root}: {[t.child for t in pending]}')
        for transform in ready:
            parent = poses[transform.parent]
            offset = rotate(parent.rotation, transform.translation)
            poses[transform.child] = Transform(
                root, transform.child,
                tuple(p + o for p, o in zip(parent.translation, offset)),
                multiply(parent.rotation, transform.rotation))
            pending.remove(transform)
    return poses
