"""
Segment inertial parameters of the human body from published anthropometric tables.

Two tables, both as plain data and plain functions of body mass, segment length and height:

* ``WINTER``: D. A. Winter, Biomechanics and Motor Control of Human Movement, 4th ed. (2009),
  Table 4.1 (after Dempster 1955): mass fraction of body mass, centre of mass (COM) as a fraction
  of the segment length from its proximal end, radius of gyration as a fraction of the segment
  length about the COM, the proximal and the distal end. One radius per segment: Winter gives the
  sagittal/frontal one, which is what a sagittal model needs.
* ``DE_LEVA``: P. de Leva, Adjustments to Zatsiorsky-Seluyanov's segment inertia parameters,
  J. Biomech. 29(9):1223-1230 (1996), Table 4, male and female: mass fraction, COM from the
  proximal (``origin``) end and three radii of gyration about the COM (sagittal, i.e. about the
  medio-lateral axis; transverse, about the antero-posterior axis; longitudinal), for 3-D models.

Segment lengths from height when a subject has no measured lengths: the Drillis and Contini (1966)
proportions of Winter's Figure 4.1 (``LENGTH_FRACTION_OF_HEIGHT``).

Conventions: masses in kg, lengths in m, moments of inertia in kg m^2. "Proximal" is the end named
first in each table's definition (``proximal``/``distal`` fields). The head-neck row of Winter has
its COM at the proximal end of a C7-T1 to ear-canal segment (ratio 1.000), as in the book.
"""

from dataclasses import dataclass
import math
from typing import Dict, Tuple


@dataclass(frozen=True)
class WinterSegment:
    """One row of Winter (2009) Table 4.1; fractions are of body mass or segment length."""

    proximal: str
    distal: str
    mass_fraction: float
    com_from_proximal: float
    gyration_com: float
    gyration_proximal: float
    gyration_distal: float


@dataclass(frozen=True)
class DeLevaSegment:
    """
    One row of de Leva (1996) Table 4 for one sex.

    Radii are fractions of the segment length, about the COM: ``sagittal`` about the
    medio-lateral axis (the one a sagittal-plane model rotates about), ``transverse`` about the
    antero-posterior axis, ``longitudinal`` about the segment's long axis.
    """

    proximal: str
    distal: str
    mass_fraction: float
    com_from_proximal: float
    sagittal: float
    transverse: float
    longitudinal: float


@dataclass(frozen=True)
class SegmentInertia:
    """Mass, COM distance from the proximal end and moment of inertia about the COM."""

    mass_kg: float
    com_from_proximal_m: float
    inertia_com_kg_m2: float


# Winter (2009) Table 4.1. Radii of gyration about the proximal and distal ends are in the table;
# the trunk rows without a published radius carry NaN so that using them fails loudly.
_NAN = float('nan')
WINTER: Dict[str, WinterSegment] = {
    'hand': WinterSegment('wrist axis', 'knuckle II middle finger',
                          0.006, 0.506, 0.297, 0.587, 0.577),
    'forearm': WinterSegment('elbow axis', 'ulnar styloid', 0.016, 0.430, 0.303, 0.526, 0.647),
    'upper_arm': WinterSegment('glenohumeral axis', 'elbow axis',
                               0.028, 0.436, 0.322, 0.542, 0.645),
    'forearm_hand': WinterSegment('elbow axis', 'ulnar styloid',
                                  0.022, 0.682, 0.468, 0.827, 0.565),
    'total_arm': WinterSegment('glenohumeral joint', 'ulnar styloid',
                               0.050, 0.530, 0.368, 0.645, 0.596),
    'foot': WinterSegment('lateral malleolus', 'head metatarsal II',
                          0.0145, 0.50, 0.475, 0.690, 0.690),
    'shank': WinterSegment('femoral condyles', 'medial malleolus',
                           0.0465, 0.433, 0.302, 0.528, 0.643),
    'thigh': WinterSegment('greater trochanter', 'femoral condyles',
                           0.100, 0.433, 0.323, 0.540, 0.653),
    'foot_shank': WinterSegment('femoral condyles', 'medial malleolus',
                                0.061, 0.606, 0.416, 0.735, 0.572),
    'total_leg': WinterSegment('greater trochanter', 'medial malleolus',
                               0.161, 0.447, 0.326, 0.560, 0.650),
    'head_neck': WinterSegment('C7-T1 and 1st rib', 'ear canal',
                               0.081, 1.000, 0.495, 1.116, 0.495),
    'thorax': WinterSegment('C7-T1', 'T12-L1 and diaphragm', 0.216, 0.82, _NAN, _NAN, _NAN),
    'abdomen': WinterSegment('T12-L1', 'L4-L5', 0.139, 0.44, _NAN, _NAN, _NAN),
    'pelvis': WinterSegment('L4-L5', 'greater trochanter', 0.142, 0.105, _NAN, _NAN, _NAN),
    'thorax_abdomen': WinterSegment('C7-T1', 'L4-L5', 0.355, 0.63, _NAN, _NAN, _NAN),
    'abdomen_pelvis': WinterSegment('T12-L1', 'greater trochanter',
                                    0.281, 0.27, _NAN, _NAN, _NAN),
    # Winter's trunk rows run from the greater trochanter (proximal, the hip end) up to the
    # glenohumeral joint: the radii satisfy r_prox^2 = r_com^2 + com^2 with that orientation.
    'trunk': WinterSegment('greater trochanter', 'glenohumeral joint',
                           0.497, 0.50, _NAN, _NAN, _NAN),
    'trunk_head_neck': WinterSegment('greater trochanter', 'glenohumeral joint',
                                     0.578, 0.66, 0.503, 0.830, 0.607),
    'hat': WinterSegment('greater trochanter', 'glenohumeral joint',
                         0.678, 0.626, 0.496, 0.798, 0.621),
}

# de Leva (1996) Table 4 (endpoints: VERT vertex, CERV C7, MIDH mid hip joint centres, SJC/EJC/
# WJC shoulder/elbow/wrist joint centres, MET3 3rd metacarpale, HJC/KJC hip/knee joint centres,
# LMAL lateral malleolus, HEEL, TTIP tip of the longest toe). Percentages as fractions.
DE_LEVA: Dict[str, Dict[str, DeLevaSegment]] = {
    'male': {
        'head_neck': DeLevaSegment('VERT', 'CERV', 0.0694, 0.5002, 0.303, 0.315, 0.261),
        'trunk': DeLevaSegment('CERV', 'MIDH', 0.4346, 0.5138, 0.328, 0.306, 0.169),
        'upper_arm': DeLevaSegment('SJC', 'EJC', 0.0271, 0.5772, 0.285, 0.269, 0.158),
        'forearm': DeLevaSegment('EJC', 'WJC', 0.0162, 0.4574, 0.276, 0.265, 0.121),
        'hand': DeLevaSegment('WJC', 'MET3', 0.0061, 0.7900, 0.628, 0.513, 0.401),
        'thigh': DeLevaSegment('HJC', 'KJC', 0.1416, 0.4095, 0.329, 0.329, 0.149),
        'shank': DeLevaSegment('KJC', 'LMAL', 0.0433, 0.4459, 0.255, 0.249, 0.103),
        'foot': DeLevaSegment('HEEL', 'TTIP', 0.0137, 0.4415, 0.257, 0.245, 0.124),
    },
    'female': {
        'head_neck': DeLevaSegment('VERT', 'CERV', 0.0668, 0.4841, 0.271, 0.295, 0.263),
        'trunk': DeLevaSegment('CERV', 'MIDH', 0.4257, 0.4964, 0.307, 0.292, 0.147),
        'upper_arm': DeLevaSegment('SJC', 'EJC', 0.0255, 0.5754, 0.278, 0.260, 0.148),
        'forearm': DeLevaSegment('EJC', 'WJC', 0.0138, 0.4559, 0.261, 0.257, 0.094),
        'hand': DeLevaSegment('WJC', 'MET3', 0.0056, 0.7474, 0.531, 0.454, 0.335),
        'thigh': DeLevaSegment('HJC', 'KJC', 0.1478, 0.3612, 0.369, 0.364, 0.162),
        'shank': DeLevaSegment('KJC', 'LMAL', 0.0481, 0.4416, 0.271, 0.267, 0.093),
        'foot': DeLevaSegment('HEEL', 'TTIP', 0.0129, 0.4014, 0.299, 0.279, 0.139),
    },
}

# Segment lengths as fractions of standing height H: Drillis and Contini (1966), in Winter (2009)
# Figure 4.1 (heights of landmarks: ankle 0.039 H, knee 0.285 H, greater trochanter 0.530 H,
# shoulder 0.818 H; head-neck from shoulder to vertex 0.182 H).
LENGTH_FRACTION_OF_HEIGHT: Dict[str, float] = {
    'ankle_height': 0.039,
    'shank': 0.285 - 0.039,
    'thigh': 0.530 - 0.285,
    'trunk': 0.818 - 0.530,
    'head_neck': 1.000 - 0.818,
    'upper_arm': 0.186,
    'forearm': 0.146,
    'hand': 0.108,
    'foot': 0.152,
    'foot_width': 0.055,
    'hip_width': 0.191,
    'shoulder_width': 0.259,
}

SEXES = tuple(DE_LEVA)


def _winter_row(segment: str) -> WinterSegment:
    try:
        return WINTER[segment]
    except KeyError:
        raise KeyError(f'unknown Winter segment {segment!r}; known: {sorted(WINTER)}') from None


def _de_leva_row(segment: str, sex: str) -> DeLevaSegment:
    if sex not in DE_LEVA:
        raise KeyError(f'unknown sex {sex!r} for de Leva (1996); known: {list(SEXES)}')
    try:
        return DE_LEVA[sex][segment]
    except KeyError:
        raise KeyError(
            f'unknown de Leva segment {segment!r}; known: {sorted(DE_LEVA[sex])}') from None


def _check_positive(name: str, value: float) -> None:
    if not (value > 0.0 and math.isfinite(value)):
        raise ValueError(f'{name} must be a positive finite number, got {value!r}')


def segment_mass(segment: str, body_mass_kg: float) -> float:
    """Return the mass of a Winter segment (kg) for a body of ``body_mass_kg``."""
    _check_positive('body_mass_kg', body_mass_kg)
    return _winter_row(segment).mass_fraction * body_mass_kg


def segment_com(segment: str, length_m: float) -> float:
    """Return the distance (m) from the proximal end to the COM of a Winter segment."""
    _check_positive('length_m', length_m)
    return _winter_row(segment).com_from_proximal * length_m


def segment_inertia(segment: str, body_mass_kg: float, length_m: float,
                    about: str = 'com') -> float:
    """
    Return a Winter segment's moment of inertia (kg m^2) in the sagittal plane.

    ``about`` is 'com', 'proximal' or 'distal' (Winter's three radii of gyration).
    """
    row = _winter_row(segment)
    radius = {'com': row.gyration_com, 'proximal': row.gyration_proximal,
              'distal': row.gyration_distal}.get(about)
    if radius is None:
        raise ValueError(f"about must be 'com', 'proximal' or 'distal', got {about!r}")
    if math.isnan(radius):
        raise ValueError(f'Winter Table 4.1 gives no radius of gyration for {segment!r}')
    return segment_mass(segment, body_mass_kg) * (radius * length_m) ** 2


def winter_segment(segment: str, body_mass_kg: float, length_m: float) -> SegmentInertia:
    """Return mass, COM distance from the proximal end and COM inertia of a Winter segment."""
    return SegmentInertia(segment_mass(segment, body_mass_kg), segment_com(segment, length_m),
                          segment_inertia(segment, body_mass_kg, length_m))


def de_leva_mass(segment: str, body_mass_kg: float, sex: str) -> float:
    """Return the mass (kg) of a de Leva (1996) segment."""
    _check_positive('body_mass_kg', body_mass_kg)
    return _de_leva_row(segment, sex).mass_fraction * body_mass_kg


def de_leva_com(segment: str, length_m: float, sex: str) -> float:
    """Return the distance (m) from the proximal end to the COM of a de Leva segment."""
    _check_positive('length_m', length_m)
    return _de_leva_row(segment, sex).com_from_proximal * length_m


def de_leva_principal_inertia(segment: str, body_mass_kg: float, length_m: float,
                              sex: str) -> Tuple[float, float, float]:
    """
    Return the principal moments of inertia about the COM (kg m^2) of a de Leva segment.

    Order: (about the medio-lateral axis, the antero-posterior axis, the long axis), i.e.
    (sagittal, transverse, longitudinal) radii of Table 4 squared times the mass.
    """
    row = _de_leva_row(segment, sex)
    mass = de_leva_mass(segment, body_mass_kg, sex)
    _check_positive('length_m', length_m)
    sagittal, transverse, longitudinal = (mass * (r * length_m) ** 2
                                          for r in (row.sagittal, row.transverse,
                                                    row.longitudinal))
    return sagittal, transverse, longitudinal


def de_leva_segment(segment: str, body_mass_kg: float, length_m: float,
                    sex: str) -> SegmentInertia:
    """Return mass, COM distance and sagittal COM inertia of a de Leva segment."""
    return SegmentInertia(de_leva_mass(segment, body_mass_kg, sex),
                          de_leva_com(segment, length_m, sex),
                          de_leva_principal_inertia(segment, body_mass_kg, length_m, sex)[0])


def segment_length_from_height(segment: str, height_m: float) -> float:
    """Return a segment length (m) from standing height (Drillis and Contini proportions)."""
    _check_positive('height_m', height_m)
    try:
        return LENGTH_FRACTION_OF_HEIGHT[segment] * height_m
    except KeyError:
        raise KeyError(f'no height proportion for {segment!r}; known: '
                       f'{sorted(LENGTH_FRACTION_OF_HEIGHT)}') from None


def parallel_axis(inertia_com_kg_m2: float, mass_kg: float, distance_m: float) -> float:
    """Return the moment of inertia about an axis ``distance_m`` from the COM (Steiner)."""
    return inertia_com_kg_m2 + mass_kg * distance_m ** 2


def combine(parts: Tuple[Tuple[float, float, float], ...]) -> SegmentInertia:
    """
    Lump collinear parts into one body.

    ``parts`` are (mass, COM position along a common axis from a common origin, COM inertia);
    returns the total mass, its COM position on that axis and the inertia about it.
    """
    total = sum(p[0] for p in parts)
    _check_positive('total mass', total)
    com = sum(p[0] * p[1] for p in parts) / total
    inertia = sum(parallel_axis(p[2], p[0], p[1] - com) for p in parts)
    return SegmentInertia(total, com, inertia)
