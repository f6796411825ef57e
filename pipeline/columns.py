"""What a raw file's column names say: sensor triples (name stem + axis), sensor kind, unit hints.

Used by `init` (to draft columns without mixing sensors) and by ingest (to name the columns a
user should choose instead). Pure string handling, no I/O.

A triple is three columns whose names differ only in the axis token (``x/y/z``,
``alpha/beta/gamma`` or ``1/2/3``): ``m_accG_x, m_accG_y, m_accG_z`` is one triple of stem
``m_accG``; ``m_acc_x`` belongs to another (stem ``m_acc``) and is never mixed into it.

``alpha/beta/gamma`` follow the W3C DeviceMotion convention of browser and phone-logger apps
(``rotationRate.alpha`` is the rate about the device's z axis, ``beta`` about x, ``gamma`` about y),
so such a triple is ordered beta, gamma, alpha (x, y, z); data/manifests/make_manifests.py maps
the trundlewheel files the same way.
"""
from __future__ import annotations

import re
from dataclasses import dataclass

_AXES = {"x": 0, "y": 1, "z": 2, "beta": 0, "gamma": 1, "alpha": 2, "1": 0, "2": 1, "3": 2}  # W3C: alpha about z
#: axis tokens that name rotations rather than axes (their order is a convention: say so)
ANGLE_AXES = ("alpha", "beta", "gamma")
_UNIT_IN_NAME = re.compile(r"\s*[\(\[]([^)\]]*)[\)\]]\s*")
_SPLIT = re.compile(r"[\s_\-.:]+")
_GLUED = re.compile(r"^(?P<stem>.*[A-Za-z])(?P<axis>[XYZxyz123])$")

GYRO_NAME = re.compile(r"gyr|gyro|rotrate|rot_?tate|rotation ?rate|rate|omega|angvel|angular|^w$|^g$|^rot", re.I)
ACC_NAME = re.compile(r"acc|^a$|^l$|linear|^lin", re.I)
OTHER_NAME = re.compile(r"mag|orient|euler|quat|angle|roll|pitch|yaw|^o$|lat|lon|gps|pos|vel|light|press|temp",
                        re.I)
LINEAR_NAME = re.compile(r"lin|user|without|no_?g|body", re.I)
TIME_NAME = re.compile(r"time|^t$|^t[_\- (]|stamp|^ts|packet|counter|^sample|^index$", re.I)

#: unit words in names -> manifest units
ACC_UNIT_WORDS = {"g": "g", "mg": "mg", "m/s^2": "m/s^2", "m/s2": "m/s^2", "m/s²": "m/s^2", "ms2": "m/s^2",
                  "ms-2": "m/s^2", "mps2": "m/s^2"}
GYRO_UNIT_WORDS = {"dps": "deg/s", "deg/s": "deg/s", "deg": "deg/s", "°/s": "deg/s", "degs": "deg/s",
                   "rad/s": "rad/s", "rad": "rad/s", "rads": "rad/s", "radps": "rad/s"}
TIME_UNIT_WORDS = {"s": "s", "sec": "s", "secs": "s", "ms": "ms", "msec": "ms", "us": "us", "µs": "us",
                   "usec": "us", "ns": "ns", "nsec": "ns"}


@dataclass(frozen=True)
class Triple:
    """Three columns of one sensor: their names in axis order, the stem and the unit words."""

    stem: str
    columns: tuple[str, str, str]
    kind: str  # "acc", "gyro", "other" or "unknown"
    unit_words: tuple[str, ...]

    @property
    def linear_by_name(self) -> bool:
        """The name says gravity is removed (linear / user acceleration)."""
        return self.kind == "acc" and bool(LINEAR_NAME.search(self.stem))


def split_name(name: str) -> tuple[str, str, tuple[str, ...]] | None:
    """(stem, axis token, unit words) of a column name, or None when it names no axis.

    ``m_accG_x`` -> (``m_accG``, ``x``, ()); ``acc_x_g`` -> (``acc``, ``x``, (``g``,));
    ``Linear Acceleration y (m/s^2)`` -> (``Linear Acceleration``, ``y``, (``m/s^2``,));
    ``ax`` -> (``a``, ``x``, ()); ``Gyr_Z`` -> (``Gyr``, ``z``, ()).
    """
    units = tuple(u.strip().lower() for u in _UNIT_IN_NAME.findall(name))
    bare = _UNIT_IN_NAME.sub(" ", name).strip()
    tokens = [t for t in _SPLIT.split(bare) if t]
    if not tokens:
        return None
    for i in range(len(tokens) - 1, -1, -1):
        tok = tokens[i].lower()
        if tok in _AXES and (i > 0 or len(tokens) == 1) and not tok.isdigit():
            stem = "_".join(tokens[:i])
            return stem, tok, units + tuple(t.lower() for t in tokens[i + 1:])
    if len(tokens) >= 2 and tokens[0].lower() in _AXES and not tokens[0].isdigit():
        return "_".join(tokens[1:]), tokens[0].lower(), units  # "X-Axis", "x acceleration"
    if len(tokens) >= 2 and tokens[-1].lower() in _UNIT_TOKENS:  # "ax_g", "gx_dps": glued axis, then a unit
        units, tokens = units + (tokens[-1].lower(),), tokens[:-1]
    last = tokens[-1]
    m = _GLUED.match(last)
    if m and len(last) <= 12:
        stem = "_".join(tokens[:-1] + [m.group("stem")])
        return stem, m.group("axis").lower(), units
    return None


#: unit words that may follow a glued axis token (``ax_g``, ``gx_dps``, ``az_ms2``)
_UNIT_TOKENS = frozenset(ACC_UNIT_WORDS) | frozenset(GYRO_UNIT_WORDS)


def sensor_kind(stem: str) -> str:
    """``acc``, ``gyro``, ``other`` (magnetometer, orientation, gravity, position …) or ``unknown``."""
    if re.search(r"grav", stem, re.I) and not re.search(r"acc", stem, re.I):
        return "other"
    if OTHER_NAME.search(stem):
        return "other"
    if ACC_NAME.search(stem):
        return "acc"
    if GYRO_NAME.search(stem):
        return "gyro"
    return "unknown"


def find_triples(columns: list[str]) -> list[Triple]:
    """Every complete axis triple among ``columns``, in the order of their first column."""
    groups: dict[str, dict[str, str]] = {}
    units: dict[str, tuple[str, ...]] = {}
    for c in columns:
        parsed = split_name(str(c))
        if parsed is None:
            continue
        stem, axis, words = parsed
        groups.setdefault(stem, {})
        key = str(_AXES[axis])
        if key not in groups[stem]:
            groups[stem][key] = c
            units[stem] = units.get(stem, ()) + tuple(w for w in words if w not in units.get(stem, ()))
    out = []
    for stem, axes in groups.items():
        if set(axes) == {"0", "1", "2"}:
            out.append(Triple(stem, (axes["0"], axes["1"], axes["2"]), sensor_kind(stem), units[stem]))
    order = {c: i for i, c in enumerate(columns)}
    return sorted(out, key=lambda tr: order[tr.columns[0]])


def unit_from_words(words: tuple[str, ...], table: dict[str, str]) -> str | None:
    """The manifest unit named by one of a column's unit words, if any."""
    for w in words:
        w = w.strip().lower().replace(" ", "")
        if w in table:
            return table[w]
    return None


#: Android ``Sensor.TYPE_*`` codes an event-style log may write instead of names:
#: 1 accelerometer, 4 gyroscope, 35 accelerometer (uncalibrated), 16 gyroscope (uncalibrated).
_ANDROID_TYPE_CODES = {"1": ("acc", 0), "4": ("gyro", 0), "35": ("acc", 1), "16": ("gyro", 1)}
_ROW_SENSOR_WORDS = re.compile(r"acc|gyr|mag|grav|orient|rot|linear|light|press|prox|step|gps|loc|temp|humid",
                               re.I)


def row_sensor(value: str) -> tuple[str, int] | None:
    """What one value of an event-style log's sensor column names: (``acc`` | ``gyro``, rank) or None.

    ``ACC``, ``Accelerometer``, ``android.sensor.accelerometer``, ``TotalAcceleration`` and the
    Android type code 1 name the accelerometer (rank 0; ``…_uncalibrated`` / code 35 rank 1);
    ``GYRO``, ``android.sensor.gyroscope``, code 4 the gyro. Gravity-free (``linear``, ``user``)
    and gravity rows are neither.
    """
    v = value.strip().lower()
    if v in _ANDROID_TYPE_CODES:
        return _ANDROID_TYPE_CODES[v]
    if re.search(r"linear|lin_?acc|user|body", v) or ("grav" in v and "with" not in v):
        return None
    rank = 1 if "uncal" in v else 0
    if "gyr" in v:
        return ("gyro", rank)
    if "acc" in v:
        return ("acc", rank)
    return None


def row_sensor_values(counts: list[tuple[str, int]]) -> dict[str, str]:
    """The value that names ``acc`` and the one that names ``gyro`` (where any does) among an
    event-style log's sensor-column values and their row counts: the best :func:`row_sensor` rank
    (calibrated before uncalibrated), then the most rows, then the first in ``counts``."""
    best: dict[str, tuple[int, int]] = {}
    out: dict[str, str] = {}
    for v, n in counts:
        k = row_sensor(v)
        if k is not None and (k[0] not in best or (k[1], -n) < best[k[0]]):
            best[k[0]], out[k[0]] = (k[1], -n), v
    return out


def names_sensors(values: list[str]) -> bool:
    """Whether the distinct values of a text column look like an event-style log's sensor names
    (at least one names the accelerometer or gyro, and at least two name some sensor)."""
    named = [v for v in values if row_sensor(v) is not None or _ROW_SENSOR_WORDS.search(v)]
    return len(named) >= 2 and any(row_sensor(v) is not None for v in values)
