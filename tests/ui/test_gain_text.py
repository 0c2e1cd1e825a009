"""Gains a person types, and gain presets: parsed, or refused in one line naming the gain
and its range."""

from __future__ import annotations

import math

import pytest
from hypothesis import given
from hypothesis import strategies as st

from gcs.core.smc import GAIN_NAMES
from gcs.ui.gains import (
    DEFAULT_LIMITS,
    GAIN_SYMBOLS,
    format_preset,
    parse_preset,
    parse_typed_gains,
)

LIMITS = dict(DEFAULT_LIMITS)


def test_symbols_names_and_separators() -> None:
    got = parse_typed_gains("λx=2.5, σz: 0.3; lambda_psi 1.5 eps=0.2", LIMITS)
    assert got == {"lambda_x": 2.5, "sigma_z": 0.3, "lambda_psi": 1.5, "epsilon": 0.2}


@pytest.mark.parametrize(
    ("text", "words"),
    [
        ("", ["nothing typed"]),
        ("λx", ["'λx' has no value"]),
        ("kp=3", ["unknown gain 'kp'", "λx", "ε"]),
        ("λx=abc", ["λx (lambda_x) must be a number in [0.1, 20]", "'abc'"]),
        ("λx=50", ["λx (lambda_x) must be in [0.1, 20], got 50"]),
        ("λz=40.5", ["λz (lambda_z) must be in [0.1, 40], got 40.5"]),
        ("σx=-1", ["σx (sigma_x) must be in [0, 10], got -1"]),
        ("ε=nan", ["ε (epsilon) must be in [0.0001, 5], got nan"]),
        ("λx=inf", ["got inf"]),
        ("λx=1 lambda_x=2", ["λx (lambda_x) is typed twice"]),
    ],
)
def test_refusals_name_the_gain_and_the_range(text: str, words: list[str]) -> None:
    with pytest.raises(ValueError) as info:
        parse_typed_gains(text, LIMITS)
    message = str(info.value)
    assert message.startswith("typed gains: ") and "\n" not in message
    for w in words:
        assert w in message, message


def test_the_controllers_limits_win_over_the_defaults() -> None:
    narrow = {**LIMITS, "lambda_x": (0.5, 4.0)}
    with pytest.raises(ValueError, match=r"\[0.5, 4\], got 4.5"):
        parse_typed_gains("λx=4.5", narrow)
    assert parse_typed_gains("λx=4", narrow) == {"lambda_x": 4.0}


@given(
    st.dictionaries(
        st.sampled_from(GAIN_NAMES),
        st.floats(0.0, 1.0),
        min_size=1,
    ),
    st.booleans(),
    st.sampled_from(["=", ": ", " "]),
)
def test_any_in_range_set_round_trips(fractions: dict[str, float], symbols: bool, sep: str) -> None:
    gains = {n: LIMITS[n][0] + f * (LIMITS[n][1] - LIMITS[n][0]) for n, f in fractions.items()}
    text = ", ".join(f"{GAIN_SYMBOLS[n] if symbols else n}{sep}{v!r}" for n, v in gains.items())
    assert parse_typed_gains(text, LIMITS) == gains


@given(st.text(max_size=40))
def test_any_text_parses_or_is_refused_in_one_line(text: str) -> None:
    try:
        got = parse_typed_gains(text, LIMITS)
    except ValueError as exc:
        assert "\n" not in str(exc) and str(exc).startswith("typed gains: ")
    else:
        for name, value in got.items():
            lo, hi = LIMITS[name]
            assert math.isfinite(value) and lo <= value <= hi


def test_presets_round_trip_and_refuse_out_of_range() -> None:
    gains = {"lambda_x": 2.0, "sigma_z": 0.5, "epsilon": 0.1}
    assert parse_preset(format_preset(gains), LIMITS) == gains
    with pytest.raises(ValueError, match=r"lambda_x must be in \[0.1, 20\], got 99"):
        parse_preset("[gains]\nlambda_x = 99\n", LIMITS)
    with pytest.raises(ValueError, match="not valid TOML"):
        parse_preset("[gains", LIMITS)


def test_the_laws_gains_can_be_typed_and_kept_in_a_preset() -> None:
    typed = parse_typed_gains("λix=3 k2y: 0.5 gamma 4", LIMITS)
    assert typed == {"lambda_i_x": 3.0, "k2_y": 0.5, "gamma": 4.0}
    with pytest.raises(ValueError, match=r"k1z \(k1_z\) must be in \[0, 20\], got 30"):
        parse_typed_gains("k1z=30", LIMITS)
    assert parse_preset(format_preset({"lambda_x": 2.0, "rho": 0.1}), LIMITS) == {
        "lambda_x": 2.0,
        "rho": 0.1,
    }
