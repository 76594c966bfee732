"""ITU-R P.2040 materials and the Fresnel losses, against the formulas written out here."""

import numpy as np
import pytest

from stages.materials import (
    CONCRETE,
    circular_losses_db,
    reflection_loss_db,
    relative_permittivity,
)

F_L1 = 1575.42e6
GLASS = {"a": 6.31, "b": 0.0, "c": 0.0036, "d": 1.3394}  # ITU-R P.2040-1 Table 3


def _eta(f_hz, m):  # P.2040-1 eqs. 9a, 9b
    f = f_hz / 1e9
    return m["a"] * f ** m["b"] - 1j * 17.98 * m["c"] * f ** m["d"] / f


def _snell(cos_i, eta):  # TE and TM reflection (Born & Wolf), in the sign convention where
    # Γ_TM = −Γ_TE at normal incidence (DESIGN.md §3)
    cos_t = np.sqrt(1 - (1 - cos_i ** 2) / eta + 0j)  # Snell: n sin θt = sin θi, n = √η
    n = np.sqrt(eta + 0j)
    te = (cos_i - n * cos_t) / (cos_i + n * cos_t)
    tm = (n * cos_i - cos_t) / (n * cos_i + cos_t)
    return te, tm


def test_permittivity_follows_both_power_laws():
    assert relative_permittivity(2e9, {"a": 2.0, "b": 1.0, "c": 0.0, "d": 0.0}) == 4.0
    eta = relative_permittivity(3e9, {"a": 1.0, "b": 0.0, "c": 0.5, "d": 2.0})
    assert eta == pytest.approx(1.0 - 1j * 17.98 * 0.5 * 9.0 / 3.0)
    assert relative_permittivity(F_L1) == pytest.approx(_eta(F_L1, CONCRETE), rel=1e-12)


def test_reflection_loss_of_another_material():
    c = np.linspace(0.05, 1.0, 20)
    te, tm = _snell(c, _eta(F_L1, GLASS))
    mean_power = 0.5 * (np.abs(te) ** 2 + np.abs(tm) ** 2)  # co- plus cross-polar
    assert reflection_loss_db(c, F_L1, GLASS) == pytest.approx(-10 * np.log10(mean_power))
    assert not np.allclose(reflection_loss_db(c, F_L1, GLASS), reflection_loss_db(c, F_L1))


def test_circular_losses_against_snell():
    c = np.linspace(0.02, 0.98, 25)
    for material in (CONCRETE, GLASS):
        te, tm = _snell(c, _eta(F_L1, material))
        co_db, cross_db = circular_losses_db(c, F_L1, material)
        assert co_db == pytest.approx(-20 * np.log10(np.abs((te + tm) / 2)), rel=1e-9)
        assert cross_db == pytest.approx(-20 * np.log10(np.abs((te - tm) / 2)), rel=1e-9)
    co_db, cross_db = circular_losses_db(np.array([1.0]), F_L1)  # normal incidence
    assert co_db[0] > 200.0  # RHCP turns (to rounding) fully into LHCP
    assert cross_db[0] == pytest.approx(-20 * np.log10(abs(_snell(1.0, _eta(F_L1, CONCRETE))[0])))
