"""Bad input to the physics core is a MewInputError whose message names the offending value."""

from __future__ import annotations

import pytest

from mew.errors import MewInputError
from mew.params import WheelParams, paper_wheel
from mew.system import assemble

CONTACT = ["ring", "smeared_foundation", "ground_contact"]


pytestmark = pytest.mark.usefixtures("quiet_mew_warnings")


@pytest.mark.parametrize(
    ("make", "words"),
    [
        (lambda: WheelParams(hinges=2), ["hinges", "2"]),
        (lambda: WheelParams(hinges=6.5), ["hinges", "6.5"]),
        (lambda: WheelParams(R=-1), ["R", "-1"]),
        (lambda: WheelParams(rho=float("nan")), ["rho", "nan"]),
        (lambda: WheelParams(EI=0.0), ["EI", "0.0"]),
        (lambda: WheelParams(k_r=0.0), ["k_r", "0.0"]),
        (lambda: WheelParams(k_v=float("inf")), ["k_v", "inf"]),
        (lambda: WheelParams(eta=2.0), ["eta", "2.0"]),
        (lambda: WheelParams(hinge_width_deg=40.0), ["hinge_width_deg", "40.0"]),
        (lambda: WheelParams(hinge_pretension=-1.0), ["hinge_pretension", "-1.0"]),
        (lambda: WheelParams.from_dict({"rho": "heavy"}), ["rho", "heavy"]),
        (lambda: WheelParams.from_dict({"rhoo": 1.0}), ["rhoo"]),
        (lambda: paper_wheel().with_hinges(1), ["hinges", "1"]),
    ],
)
def test_bad_parameters(make, words):
    with pytest.raises(MewInputError) as exc:
        make()
    for w in words:
        assert w in str(exc.value)


@pytest.mark.parametrize(
    ("kwargs", "words"),
    [
        ({"physics": ["ring", "smeared_foundation", "tyre_magic"]}, ["tyre_magic"]),
        ({"physics": ["smeared_foundation"]}, ["ring"]),
        (
            {"physics": ["ring", "smeared_foundation", "discrete_hinges"]},
            ["smeared_foundation", "discrete_hinges"],
        ),
        ({"harmonics": 1}, ["harmonics", "1"]),
        ({"harmonics": 500}, ["harmonics", "500"]),
        ({"frame": "road"}, ["frame", "road"]),
        ({"speed_kmh": -10.0, "physics": ["ring", "smeared_foundation", "rotation"]}, ["speed_kmh", "-10"]),
        ({"speed_kmh": 30.0}, ["rotation"]),
        ({"load_n": 100.0}, ["ground_contact"]),
        ({"physics": CONTACT, "frame": "ground", "load_n": -5.0}, ["load_n", "-5.0"]),
        ({"physics": CONTACT, "frame": "ground", "load_n": float("nan")}, ["load_n", "nan"]),
    ],
)
def test_bad_assembly_requests(kwargs, words):
    kw = dict(kwargs)
    physics = kw.pop("physics", ("ring", "smeared_foundation"))
    with pytest.raises(MewInputError) as exc:
        assemble(paper_wheel(), physics, **kw)
    for w in words:
        assert w in str(exc.value)


@pytest.mark.parametrize("load", [1e5, 1e7])
def test_load_beyond_the_linear_ring_model(load):
    # over 5 % of R of radial deflection (37.7 mm at 1e5 N, 2.5 m at 1e7 N): refused, naming the load
    with pytest.raises(MewInputError) as exc:
        assemble(paper_wheel(), CONTACT, frame="ground", load_n=load, harmonics=30)
    msg = str(exc.value)
    assert f"{load:g}" in msg and "5%" in msg
