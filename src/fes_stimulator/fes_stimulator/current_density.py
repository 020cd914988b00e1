"""
Root-mean-square current density of a biphasic pulse train over the electrode area.

Derivation. The RehaStim delivers charge-balanced rectangular biphasic pulses
(docs/protocols.md): each pulse is +I for the pulse width ``pw`` then -I for ``pw`` (the
pulse width is that of each phase), and ``n`` pulses (1 single, 2 doublet, 3 triplet) are given
per period T = 1/f. The current is +-I during a total time 2 n pw of each period and zero
otherwise, so its mean square is I^2 * 2 n pw / T and

    I_rms = I * sqrt(2 * n * pw * f).

Dividing by the electrode area A gives the rms current density. The warning level is 2 mA/cm^2,
after IEC 60601-2-10, which asks for attention to electrodes above 2 mA rms per cm^2.
"""

import math
from typing import List, Sequence

WARNING_MA_CM2 = 2.0   # warn above 2 mA/cm^2 rms (IEC 60601-2-10)


def rms_current_ma(current_ma: float, pulse_width_us: float, frequency_hz: float,
                   pulses_per_period: int = 1) -> float:
    """Return I_rms = I * sqrt(2 n pw f) of a symmetric biphasic pulse train, in mA."""
    duty = 2.0 * pulses_per_period * pulse_width_us * 1e-6 * frequency_hz
    if duty > 1.0:
        raise ValueError(f'pulse train with duty {duty:.3f} > 1 does not fit its period')
    return abs(current_ma) * math.sqrt(duty)


def current_density_ma_cm2(current_ma: Sequence[float], pulse_width_us: Sequence[float],
                           frequency_hz: float, electrode_area_cm2: Sequence[float],
                           pulses_per_period: int = 1) -> List[float]:
    """Return the rms current density (mA/cm^2) of each channel."""
    return [rms_current_ma(i, w, frequency_hz, pulses_per_period) / area
            for i, w, area in zip(current_ma, pulse_width_us, electrode_area_cm2)]
