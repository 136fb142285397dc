"""A model spec with one spatial field term added and its values set (shared by the field search,
:mod:`mew.diagnose.fields`, and its first-order profile, :mod:`mew.diagnose.field_linear`; its own
module so that neither imports the other)."""
from __future__ import annotations

from mew.diagnose.evaluate import ModelSpec, with_values


def spec_with(spec: ModelSpec, kind, values: dict, angles: dict) -> ModelSpec:
    """``spec`` with the field ``kind``'s term (a :class:`mew.diagnose.fields.FieldKind`) added and
    ``values`` (its depth [1] or mass [kg], centre [deg], width [deg]) set; ``angles`` the sensors'
    angles [deg] as :func:`mew.diagnose.evaluate.with_values` takes them."""
    s = spec.with_physics(add=(kind.term,))
    return with_values(s, values, angles)
