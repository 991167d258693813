"""Checking and writing openDAQ properties against the device's own metadata (no SDK import here).

Every openDAQ component is a property object: each property knows its type, its selection values, its
range and whether it is read-only. A camera's `channel_properties` / `device_properties` are checked
against that metadata before anything is written, so a typo gives a message listing what the device
really offers instead of an SDK error code. Names may be dotted ("Parent.Child") to reach nested
property objects.
"""

from __future__ import annotations

import re
from collections.abc import Mapping
from typing import Any

from ..errors import SourceConfigError

#: Selection labels like "20 kS/s", "200k", "1 MHz" -> a number, for matching a sample rate.
_NUMBER_WITH_PREFIX = re.compile(r"^\s*([-+]?\d+(?:\.\d*)?(?:[eE][-+]?\d+)?)\s*([kKM]?)")
_PREFIX = {"": 1.0, "k": 1e3, "K": 1e3, "M": 1e6}


def visible_names(obj: Any) -> list[str]:
    """The names a user can set on `obj` (visible properties, in the device's order)."""
    return [p.name for p in obj.visible_properties]


def has_path(obj: Any, path: str) -> bool:
    """Whether `obj` has the (possibly dotted) property `path`."""
    try:
        resolve(obj, path, what="", owner="")
    except SourceConfigError:
        return False
    return True


def resolve(obj: Any, path: str, what: str, owner: str) -> tuple[Any, Any]:
    """(property object holding the last name, its IProperty) for a dotted `path`."""
    names = path.split(".")
    holder = obj
    for depth, part in enumerate(names):
        if not holder.has_property(part):
            where = ".".join(names[:depth]) or owner
            raise SourceConfigError(f"{what}: {'.'.join(names[:depth + 1])!r} is not a property of {where}; "
                                    f"allowed: {visible_names(holder)}")
        if depth == len(names) - 1:
            return holder, holder.get_property(part)
        holder = holder.get_property_value(part)
    raise SourceConfigError(f"{what}: an empty property name is not allowed")


def selection_labels(prop: Any) -> list[str] | dict[int, str] | None:
    """A selection property's choices: a list (index = value) or a dict (sparse), else None."""
    values = prop.selection_values
    if values is None:
        return None
    if hasattr(values, "keys"):
        return {int(k): str(values[k]) for k in list(values.keys())}
    return [str(v) for v in values]


def _choices(labels: list[str] | dict[int, str]) -> list[str]:
    items = labels.items() if isinstance(labels, dict) else enumerate(labels)
    return [f"{index} ({label!r})" for index, label in items]


def selection_index(prop: Any, value: Any, what: str) -> int:
    """The index to write for a selection property given an index or a label."""
    labels = selection_labels(prop)
    assert labels is not None
    items = dict(labels) if isinstance(labels, dict) else dict(enumerate(labels))
    if isinstance(value, int) and not isinstance(value, bool) and value in items:
        return value
    if isinstance(value, str):
        for index, label in items.items():
            if label == value or label.lower() == value.strip().lower():
                return index
    raise SourceConfigError(f"{what}: {value!r} is not a valid value of {prop.name!r}; "
                            f"allowed: {', '.join(_choices(labels))}")


def coerce(prop: Any, value: Any, what: str) -> Any:
    """`value` converted to what the property stores, or a SourceConfigError naming the allowed values."""
    if bool(prop.read_only):
        raise SourceConfigError(f"{what}: {prop.name!r} is read-only on this device")
    if selection_labels(prop) is not None:
        return selection_index(prop, value, what)
    kind = str(prop.value_type).rsplit(".", 1)[-1]  # e.g. "ctFloat"
    try:
        if kind == "ctBool":
            if isinstance(value, str):
                if value.strip().lower() not in ("true", "false", "1", "0", "on", "off"):
                    raise ValueError(value)
                return value.strip().lower() in ("true", "1", "on")
            return bool(value)
        if kind == "ctInt":
            if isinstance(value, float) and not value.is_integer():
                raise ValueError(value)
            number: float | int = int(value)
        elif kind == "ctFloat":
            number = float(value)
        elif kind == "ctString":
            return str(value)
        else:
            return value  # structs, lists, ...: let the SDK judge
    except (TypeError, ValueError):
        raise SourceConfigError(f"{what}: {value!r} is not a valid value of {prop.name!r}, "
                                f"which holds a {kind.removeprefix('ct').lower()}") from None
    low, high = prop.min_value, prop.max_value
    if (low is not None and number < float(low)) or (high is not None and number > float(high)):
        raise SourceConfigError(f"{what}: {prop.name}={value!r} is out of range; allowed "
                                f"{'-inf' if low is None else low} .. {'inf' if high is None else high}")
    return number


class WriteRefusedError(SourceConfigError):
    """The device answered a checked write with an error: a refusal, or, on a link that died under the
    write, a lost connection (the SDK says which only in its text)."""


def apply(obj: Any, values: Mapping[str, Any], what: str, owner: str) -> None:
    """Check every name and value first, then write them (nothing is written if one is wrong)."""
    checked = []
    for path, value in values.items():
        holder, prop = resolve(obj, str(path), what, owner)
        checked.append((holder, prop, coerce(prop, value, what)))
    for holder, prop, value in checked:
        try:
            holder.set_property_value(prop.name, value)
        except RuntimeError as exc:
            raise WriteRefusedError(f"{what}: {owner} refused {prop.name}={value!r}: {exc}") from None


def number_in_label(label: str) -> float | None:
    """20000 from "20000", 20000 from "20 kS/s", None from "Auto"."""
    match = _NUMBER_WITH_PREFIX.match(label)
    return float(match.group(1)) * _PREFIX[match.group(2)] if match else None

