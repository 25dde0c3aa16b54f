"""The anti-aliasing filter of the output stage, designed like a measurement ADC's decimator.

A linear-phase FIR flat to ``PASS_FRACTION`` x the output rate (fs / 2.56, the analysers'
convention; ripple at most ``PASS_RIPPLE_DB``) and at least ``STOP_ATTENUATION_DB`` down from
``fs - PASS_FRACTION fs`` on, i.e. over everything that folds into the pass band (equiripple,
Parks-McClellan). The pass band is the usable band; content of the transition band folds only
into (usable band, fs / 2), which the monitor does not analyse.
"""

from __future__ import annotations

import numpy as np

from gear_vibration_sim.errors import ParameterError

from .limits import PASS_FRACTION

#: Anti-aliasing filter: largest deviation from 0 dB in its pass band (to ``PASS_FRACTION`` of
#: the output rate, the usable band), and its least attenuation from ``1 - PASS_FRACTION`` of
#: the output rate on (everything that folds into the pass band).
PASS_RIPPLE_DB = 0.01
STOP_ATTENUATION_DB = 90.0
# Above this many taps the equiripple design is slow and may not converge: a Kaiser window
# (same pass-band ripple as stop-band, so far flatter) instead.
_REMEZ_MAX_TAPS = 601


def anti_alias_taps(internal_rate: float, sample_rate: float) -> np.ndarray:
    """Symmetric low-pass FIR of the decimation (see the module docstring); a single unit tap
    when the output rate is the internal rate (nothing to decimate).

    The filter :func:`design_taps` designs. For the default rates it is taken from
    :mod:`.anti_alias_table`, where that design is stored: importing ``scipy.signal`` takes
    longer than the rest of a run's start-up.
    """
    from . import anti_alias_table as table

    if (internal_rate, sample_rate, PASS_FRACTION, PASS_RIPPLE_DB, STOP_ATTENUATION_DB) == table.DESIGN:
        return np.array(table.TAPS)
    return design_taps(internal_rate, sample_rate)


def design_taps(internal_rate: float, sample_rate: float) -> np.ndarray:
    """The filter of :func:`anti_alias_taps`, designed with ``scipy.signal``.

    Equiripple (Parks-McClellan, ``scipy.signal.remez``) with the stop band weighted by the ratio
    of the allowed pass- and stop-band deviations; the shortest odd length that meets both
    limits on a dense frequency grid, starting from Kaiser's length estimate. Very long filters
    (low output rates) use a Kaiser window instead (``scipy.signal.firwin``).
    """
    if internal_rate <= sample_rate:
        return np.ones(1)
    # Imported here: scipy.signal takes long to import, and a run at the default rates, whose
    # filter is stored, does not need it.
    from scipy import signal
    pass_hz = PASS_FRACTION * sample_rate
    stop_hz = sample_rate - pass_hz
    pass_dev = 10.0 ** (PASS_RIPPLE_DB / 20.0) - 1.0
    stop_dev = 10.0 ** (-STOP_ATTENUATION_DB / 20.0)
    n, beta = signal.kaiserord(STOP_ATTENUATION_DB, (stop_hz - pass_hz) / (0.5 * internal_rate))
    if n > _REMEZ_MAX_TAPS:
        taps = signal.firwin(n | 1, 0.5 * (pass_hz + stop_hz), window=("kaiser", beta), fs=internal_rate)
        if not _meets_spec(taps, internal_rate, pass_hz, stop_hz):
            raise ParameterError("sample_rate_hz", sample_rate, "a rate whose anti-aliasing filter can be designed")
        return taps
    n = max(3, int(0.7 * n)) | 1              # equiripple needs about 3/4 of Kaiser's length
    while True:
        taps = signal.remez(n, [0.0, pass_hz, stop_hz, 0.5 * internal_rate], [1.0, 0.0],
                            weight=[1.0, pass_dev / stop_dev], fs=internal_rate)
        if _meets_spec(taps, internal_rate, pass_hz, stop_hz):
            return taps
        n += 2


def _meets_spec(taps: np.ndarray, internal_rate: float, pass_hz: float, stop_hz: float) -> bool:
    """Whether ``taps`` keep the pass-band ripple and the stop-band attenuation of the module."""
    from scipy import signal
    f, h = signal.freqz(taps, worN=16384, fs=internal_rate)
    gain_db = 20.0 * np.log10(np.maximum(np.abs(h), 1e-300))
    return bool(np.all(np.abs(gain_db[f <= pass_hz]) <= PASS_RIPPLE_DB)
                and np.all(gain_db[f >= stop_hz] <= -STOP_ATTENUATION_DB))


def table_source(internal_rate: float, sample_rate: float) -> str:
    """The text of :mod:`.anti_alias_table` for these rates (the taps exact, as hexadecimal floats)."""
    taps = design_taps(internal_rate, sample_rate)
    design = (internal_rate, sample_rate, PASS_FRACTION, PASS_RIPPLE_DB, STOP_ATTENUATION_DB)
    lines = ",\n".join(f"    float.fromhex({tap.hex()!r})" for tap in taps)
    return (f'''"""The anti-aliasing filter of the default rates, as :func:`.anti_alias.design_taps` designs it.

Generated, do not edit: ``python -m gear_vibration_sim.numerics.anti_alias {internal_rate!r}
{sample_rate!r} > gear_vibration_sim/numerics/anti_alias_table.py`` (``tests/test_signal_chain.py``
checks that it is the design, bit for bit, and that the default engine uses it).
"""

#: (internal rate Hz, output rate Hz, PASS_FRACTION, PASS_RIPPLE_DB, STOP_ATTENUATION_DB)
DESIGN = {design!r}

TAPS = (
{lines},
)
''')


if __name__ == "__main__":
    import sys
    print(table_source(float(sys.argv[1]), float(sys.argv[2])), end="")
