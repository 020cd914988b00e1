"""
Forward kinematics of paper 000 (Ahmed, Huq, Ibrahim 2017): the shank-thigh-trunk-head/neck chain.

Branch 1 of the paper's Figure 3 is a planar serial chain with Denavit-Hartenberg parameters
a_i = link length, alpha_i = d_i = 0 (Table 3), rooted at joint 0 on the floor. Its product of
DH matrices (equation 4) puts each joint at the sum of the links rotated by the *cumulative*
joint angle; equations (14)-(17) are that product written out (the paper abbreviates the
cumulative sums in its subscripts). With equations (19)-(22) the cumulative reading is the only
one that stands the subject up: the fifth configuration then gives the head at
l11 + l12 + l13 + l5 = 178.0 cm for P3.

Frame: the paper's zero frame, x horizontal (positive backward for the seated configurations of
equations (19)-(21), i.e. towards the seat), y vertical up, origin at joint 0.
"""

from dataclasses import dataclass
import math
from typing import Dict, List, Sequence, Tuple

# Paper 000 Table 1: segment lengths of P3 (cm).
P3_LENGTHS_CM: Dict[str, float] = {
    'shank': 50.7, 'thigh': 43.6, 'trunk': 51.3, 'feet_to_support': 30.0, 'support': 98.0,
    'lower_arm': 25.8, 'upper_arm': 33.5, 'head_neck': 32.4,
}
P3_HEIGHT_CM = 178.0

# Paper 000 equations (19)-(22): the five configurations from sitting to standing (deg).
THETA_11_DEG = (105.0, 101.25, 97.5, 93.75, 90.0)
THETA_12_DEG = (278.0, 298.5, 319.0, 339.5, 360.0)
THETA_13_DEG = (75.0, 56.25, 37.5, 18.75, 0.0)
THETA_5_DEG = (0.0, 0.0, 0.0, 0.0, 0.0)

POINTS = ('knee', 'hip', 'neck', 'head')


@dataclass(frozen=True)
class ChainLengths:
    """Link lengths a11, a12, a13, a5 of branch 1 (any one unit)."""

    shank: float
    thigh: float
    trunk: float
    head_neck: float


P3_CHAIN = ChainLengths(P3_LENGTHS_CM['shank'], P3_LENGTHS_CM['thigh'],
                        P3_LENGTHS_CM['trunk'], P3_LENGTHS_CM['head_neck'])


def dh_matrix(theta_rad: float, a: float, alpha_rad: float = 0.0,
              d: float = 0.0) -> List[List[float]]:
    """Return the DH homogeneous transform of equation (3)."""
    ct, st = math.cos(theta_rad), math.sin(theta_rad)
    ca, sa = math.cos(alpha_rad), math.sin(alpha_rad)
    return [[ct, -st * ca, st * sa, a * ct],
            [st, ct * ca, -ct * sa, a * st],
            [0.0, sa, ca, d],
            [0.0, 0.0, 0.0, 1.0]]


def _matmul(a: List[List[float]], b: List[List[float]]) -> List[List[float]]:
    return [[sum(a[i][k] * b[k][j] for k in range(4)) for j in range(4)] for i in range(4)]


def joint_positions_dh(lengths: ChainLengths,
                       theta_deg: Sequence[float]) -> Dict[str, Tuple[float, float]]:
    """Return knee, hip, neck and head positions by multiplying the DH matrices (equation 4)."""
    links = (lengths.shank, lengths.thigh, lengths.trunk, lengths.head_neck)
    transform = [[1.0 if i == j else 0.0 for j in range(4)] for i in range(4)]
    result = {}
    for name, a, theta in zip(POINTS, links, theta_deg):
        transform = _matmul(transform, dh_matrix(math.radians(theta), a))
        result[name] = (transform[0][3], transform[1][3])
    return result


def joint_positions(lengths: ChainLengths,
                    theta_deg: Sequence[float]) -> Dict[str, Tuple[float, float]]:
    """
    Return knee, hip, neck and head positions from equations (14)-(17), closed form.

    ``theta_deg`` = (theta11, theta12, theta13, theta5), the relative DH joint angles of (18).
    """
    t11, t12, t13, t5 = (math.radians(t) for t in theta_deg)
    c1, c12, c123, c1235 = t11, t11 + t12, t11 + t12 + t13, t11 + t12 + t13 + t5
    knee = (lengths.shank * math.cos(c1), lengths.shank * math.sin(c1))
    hip = (knee[0] + lengths.thigh * math.cos(c12), knee[1] + lengths.thigh * math.sin(c12))
    neck = (hip[0] + lengths.trunk * math.cos(c123), hip[1] + lengths.trunk * math.sin(c123))
    head = (neck[0] + lengths.head_neck * math.cos(c1235),
            neck[1] + lengths.head_neck * math.sin(c1235))
    return {'knee': knee, 'hip': hip, 'neck': neck, 'head': head}


def configurations() -> List[Tuple[float, float, float, float]]:
    """Return the five configurations of equations (19)-(22), sitting first."""
    return list(zip(THETA_11_DEG, THETA_12_DEG, THETA_13_DEG, THETA_5_DEG))


def table(lengths: ChainLengths = P3_CHAIN) -> List[Dict[str, float]]:
    """Return one row per configuration: the angles and the four points' x, y."""
    rows = []
    for index, theta in enumerate(configurations(), start=1):
        row = {'configuration': index, 'theta11_deg': theta[0], 'theta12_deg': theta[1],
               'theta13_deg': theta[2], 'theta5_deg': theta[3]}
        for name, (x, y) in joint_positions(lengths, theta).items():
            row[f'{name}_x_cm'] = round(x, 3)
            row[f'{name}_y_cm'] = round(y, 3)
        rows.append(row)
    return rows
