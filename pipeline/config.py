"""Every tunable parameter, loaded from an optional ``pdr-batch.toml``.

Each stage owns one frozen dataclass of its parameters (units in the field names, defaults
documented beside the field). This module composes them: one TOML table per dataclass, e.g.

.. code-block:: toml

    [steps]
    min_step_interval_s = 0.3

    [run]
    jobs = 2

Unknown tables or keys are an error (a typo must not be ignored silently). The effective
configuration — defaults merged with the file — is serialised canonically and hashed; the hash is
stored with every run and decides, with the file hashes, which recordings must be re-processed.
"""
from __future__ import annotations

import dataclasses
import hashlib
import importlib
import inspect
import json
import logging
import math
import re
import textwrap
import tomllib
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

from pipeline.errors import ConfigError
from pipeline.files import describe_os_error, read_bytes


def check_range(name: str, value: float, lo: float | None = None, hi: float | None = None, *,
                lo_open: bool = False, hi_open: bool = False, unit: str = "") -> None:
    """Raise ValueError naming the key and its allowed range when ``value`` is outside it.

    ``lo``/``hi`` of None mean unbounded; ``lo_open``/``hi_open`` exclude the bound itself.
    """
    ok = not (isinstance(value, float) and math.isnan(value))
    if ok and lo is not None:
        ok = value > lo if lo_open else value >= lo
    if ok and hi is not None:
        ok = value < hi if hi_open else value <= hi
    if not ok:
        left = "(" if lo_open else "["
        right = ")" if hi_open else "]"
        span = f"{left}{'-inf' if lo is None else lo}, {'inf' if hi is None else hi}{right}"
        raise ValueError(f"{name} must be in {span}{' ' + unit if unit else ''}, got {value!r}")


@dataclass(frozen=True)
class IngestParams:
    """How raw files are checked at ingest.

    Attributes
    ----------
    min_duration_s : float
        A recording shorter than this (s) fails: nothing downstream can be trusted on it.
    min_samples : int
        A recording with fewer samples fails.
    max_out_of_order_fraction : float
        Out-of-order time stamps up to this fraction of the rows are sorted (with a warning);
        more means the time column is not a clock and the recording fails.
    max_duplicate_fraction : float
        Duplicate time stamps up to this fraction are dropped, keeping the first (with a warning).
    acc_norm_range_ms2 : tuple[float, float]
        Plausible range (m/s²) of the median acceleration norm; outside it the declared unit is
        taken to be wrong and the recording fails with a suggested unit.
    max_gyro_rad_s : float
        A 99th-percentile gyro magnitude above this (rad/s) means deg/s was declared as rad/s.
    max_swap_intervals : float
        A time stamp that goes back by at most this many median sample intervals is a swapped
        stamp (sorted, with a warning, while they are at most ``max_out_of_order_fraction``); a
        larger step back means the clock stepped back or was reset, and the recording fails.
    flatline_s : float
        An accelerometer axis exactly constant for longer than this (s) is a flat line (a stuck or
        disconnected sensor): a warning, and the windows there get no motion-mode label.
    decimal : str
        Decimal separator of the text files, ``"."`` or ``","``; the manifest column ``decimal``
        overrides it per recording.
    """

    min_duration_s: float = 2.0
    min_samples: int = 20
    max_out_of_order_fraction: float = 0.01
    max_duplicate_fraction: float = 0.01
    acc_norm_range_ms2: tuple[float, float] = (3.0, 40.0)
    max_gyro_rad_s: float = 35.0
    max_swap_intervals: float = 5.0
    flatline_s: float = 5.0
    decimal: str = "."

    def __post_init__(self) -> None:
        if self.decimal not in (".", ","):
            raise ValueError(f'decimal must be "." or ",", got {self.decimal!r}')
        if not self.flatline_s > 0:
            raise ValueError(f"flatline_s must be > 0 s, got {self.flatline_s}")
        if not self.max_swap_intervals >= 1:
            raise ValueError(f"max_swap_intervals must be >= 1, got {self.max_swap_intervals}")
        check_range("min_duration_s", self.min_duration_s, 0.0, unit="s")
        check_range("min_samples", self.min_samples, 2)
        check_range("max_out_of_order_fraction", self.max_out_of_order_fraction, 0.0, 1.0)
        check_range("max_duplicate_fraction", self.max_duplicate_fraction, 0.0, 1.0)
        if len(self.acc_norm_range_ms2) != 2:
            raise ValueError(f"acc_norm_range_ms2 must be two numbers [low, high] in m/s², got {list(self.acc_norm_range_ms2)}")
        lo, hi = self.acc_norm_range_ms2
        check_range("acc_norm_range_ms2 low", lo, 0.0, unit="m/s²")
        check_range("acc_norm_range_ms2 high", hi, lo, lo_open=True, unit="m/s² (above low)")
        check_range("max_gyro_rad_s", self.max_gyro_rad_s, 0.0, lo_open=True, unit="rad/s")


@dataclass(frozen=True)
class RunParams:
    """How a run is executed.

    Attributes
    ----------
    jobs : int
        Worker processes for the per-recording stage; 0 = number of CPU cores.
    report_sample_recordings : int
        How many recordings get a per-recording figure in the reports.
    memory_per_worker_mb : float
        Memory (MB) one per-recording task may use; a recording whose estimated peak exceeds it
        fails alone, before it is loaded, with a message (0 = the machine's physical memory
        divided by the number of workers; on Dask, the worker's memory limit).
    """

    jobs: int = 0
    report_sample_recordings: int = 6
    memory_per_worker_mb: float = 0.0

    def __post_init__(self) -> None:
        check_range("jobs", self.jobs, 0, MAX_JOBS, unit="(0 = all cores)")
        check_range("report_sample_recordings", self.report_sample_recordings, 0, 1000)
        check_range("memory_per_worker_mb", self.memory_per_worker_mb, 0, None, unit="MB (0 = automatic)")


#: The most worker processes a run starts (more would exhaust the machine, not speed it up).
MAX_JOBS = 512


@dataclass(frozen=True)
class StepLengthParams:
    """How the step-length model (eq. 13–16) of each calibration group is chosen (sql/040–046).

    Attributes
    ----------
    min_group_walks : int
        A calibration group with fewer calibration walks than this takes its model forms from the
        ranking pooled over all groups ('(pooled)'), and keeps its own K (eq. 14 on its walks; the
        pooled K only when it has no other walk): too few walks to choose among 24 models, enough
        to scale one (IPOL, a subject cut to 2 walks: 3.7 % selection-honest with its own K, 6.0 %
        with the pooled K). At least 3: choosing a model without the walk it predicts needs two
        other walks. A group with fewer than 3 walks is always flagged and warned about.
    model_scope : str
        ``"group"``: each group ranks the 24 models (p1…p6 × q) by its own leave-one-walk-out
        error; ``"shared"``: one ranking of the model forms for all groups (every group's
        leave-one-walk-out error with its own K, pooled), K still fitted per group.
    model_average : int
        Number of best-ranked models whose distance estimates are averaged (1 = the best model
        only). Chosen on IPOL (bench/eval_distance.py: odd vs even subjects).
    """

    min_group_walks: int = 3
    model_scope: str = "group"
    model_average: int = 8

    def __post_init__(self) -> None:
        if self.min_group_walks < 3:
            raise ValueError(f"min_group_walks must be >= 3 (a model chosen without the walk it predicts "
                             f"needs two other walks), got {self.min_group_walks}")
        if self.model_scope not in ("group", "shared"):
            raise ValueError(f"model_scope must be 'group' or 'shared', got {self.model_scope!r}")
        if not 1 <= self.model_average <= 24:
            raise ValueError(f"model_average must be between 1 and 24 (the number of models), got {self.model_average}")


#: TOML table name -> "module:DataclassName". The stage modules own their parameter classes.
SECTIONS: dict[str, str] = {
    "ingest": "pipeline.config:IngestParams",
    "run": "pipeline.config:RunParams",
    "preprocess": "pipeline.signal.preprocess:PreprocessParams",
    "steps": "pipeline.signal.steps:StepParams",
    "step_length": "pipeline.config:StepLengthParams",
    "heading": "pipeline.signal.heading:HeadingParams",
    "cadence": "pipeline.signal.cadence:CadenceParams",
    "allan": "pipeline.signal.allan:AllanParams",
    "windows": "pipeline.signal.features:WindowParams",
    "classify": "pipeline.classify_params:ClassifyParams",
    "error_models": "pipeline.signal.error_models:ErrorModelParams",
    "simulate": "pipeline.simulate:SimulationParams",
}


def _load_class(spec: str) -> type:
    module_name, cls_name = spec.split(":")
    module = importlib.import_module(module_name)
    return getattr(module, cls_name)


def _coerce(section: str, f: dataclasses.Field, value: Any) -> Any:
    """Coerce a TOML value to the dataclass field's declared type, or raise ConfigError."""
    where = f"[{section}] {f.name}"
    default = f.default if f.default is not dataclasses.MISSING else None
    kind = type(default) if default is not None else None
    if isinstance(default, bool):
        if not isinstance(value, bool):
            raise ConfigError(f"{where} must be true or false, got {value!r}")
        return value
    if isinstance(default, int):
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"{where} must be a whole number, got {value!r}")
        return value
    if isinstance(default, float):
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f"{where} must be a number, got {value!r}")
        if math.isnan(value):
            raise ConfigError(f"{where} must be a number, got nan")
        return float(value)
    if isinstance(default, tuple):
        if not isinstance(value, (list, tuple)):
            raise ConfigError(f"{where} must be a list, got {value!r}")
        if default and isinstance(default[0], (int, float)) and not isinstance(default[0], bool):
            if any(isinstance(v, bool) or not isinstance(v, (int, float)) or math.isnan(v) for v in value):
                raise ConfigError(f"{where} must be a list of numbers, got {value!r}")
            if len(default) == 2 and len(value) != 2:
                raise ConfigError(f"{where} must be a list of two numbers [low, high] like {list(default)}, "
                                  f"got {list(value)}")
            return tuple(float(v) for v in value)
        if default and isinstance(default[0], str) and not all(isinstance(v, str) for v in value):
            raise ConfigError(f"{where} must be a list of names (text), got {value!r}")
        return tuple(value)
    if isinstance(default, str):
        if not isinstance(value, str):
            raise ConfigError(f"{where} must be text, got {value!r}")
        return value
    if kind is None:
        return value
    return value


@dataclass(frozen=True)
class Config:
    """The effective configuration: one parameter object per section."""

    sections: dict[str, Any] = field(default_factory=dict)
    source: str = "defaults"

    def __getattr__(self, name: str) -> Any:
        try:
            return self.__dict__["sections"][name]
        except KeyError:
            raise AttributeError(name) from None

    def as_dict(self) -> dict[str, dict[str, Any]]:
        """Plain nested dict of every effective value (for storage and hashing)."""
        return {name: dataclasses.asdict(obj) for name, obj in sorted(self.sections.items())}

    def to_json(self) -> str:
        return json.dumps(self.as_dict(), sort_keys=True, default=list)

    @property
    def hash(self) -> str:
        """SHA-256 (first 16 hex digits) of the canonical JSON of the effective configuration."""
        return hashlib.sha256(self.to_json().encode()).hexdigest()[:16]

    def to_toml(self, comments: bool = False) -> str:
        """The effective configuration as a TOML text (what `pdr-batch.toml` could contain).

        With ``comments``, each key is preceded by its description in the stage's parameter
        class (which states its unit).
        """
        lines: list[str] = []
        for name, values in self.as_dict().items():
            lines.append(f"[{name}]")
            docs = field_docs(type(self.sections[name])) if comments else {}
            for key, value in values.items():
                if docs.get(key):
                    lines += [f"# {ln}" for ln in textwrap.wrap(docs[key], 96)]
                lines.append(f"{key} = {_toml_value(value)}")
            lines.append("")
        return "\n".join(lines)


_TYPE_WORDS = re.compile(r"^(int|float|str|bool|tuple|list|dict)\b")


def field_docs(cls: type) -> dict[str, str]:
    """The description of each attribute in a numpy-style class docstring (one line of text).

    Understands both ``name : type`` followed by an indented description and
    ``name : description`` on one line (continued on indented lines).
    """
    doc = inspect.getdoc(cls) or ""
    out: dict[str, str] = {}
    lines = doc.splitlines()
    try:
        start = next(i for i, ln in enumerate(lines) if ln.strip() == "Attributes") + 2
    except StopIteration:
        return out
    current, text = None, []

    def flush():
        if current is not None:
            joined = " ".join(t.strip() for t in text if t.strip())
            out[current] = joined

    for ln in lines[start:]:
        m = re.match(r"^(\w+)\s*:\s*(.*)$", ln)
        if m and not ln.startswith(" "):
            flush()
            current, rest = m.group(1), m.group(2)
            text = [] if _TYPE_WORDS.match(rest) else [rest]
        elif ln.startswith(" ") and current is not None:
            text.append(ln)
        elif not ln.strip():
            continue
        else:
            break
    flush()
    return out


def _toml_value(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (int, float)):
        return repr(value)
    if isinstance(value, str):
        return json.dumps(value)
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    if value is None:
        return '""'
    return json.dumps(str(value))


#: Keys renamed to the project's one spelling of a unit (m/s² is ``_ms2``): [table] old -> new.
#: A file with an old name still loads, with a warning that says the new one.
RENAMED_KEYS: dict[tuple[str, str], str] = {
    ("heading", "stationary_acc_std_max_m_s2"): "stationary_acc_std_max_ms2",
    ("allan", "static_acc_std_m_s2"): "static_acc_std_ms2",
    ("allan", "static_acc_std_max_m_s2"): "static_acc_std_max_ms2",
    ("steps", "level_fixed_mps2"): "level_fixed_ms2",
    ("steps", "stationary_std_mps2"): "stationary_std_ms2",
    ("steps", "min_peak_height_mps2"): "min_peak_height_ms2",
    ("steps", "min_rise_rate_mps3"): "min_rise_rate_ms3",
    ("cadence", "min_motion_std_mps2"): "min_motion_std_ms2",
}


def _renamed(source: str, raw: dict[str, Any]) -> None:
    """Move the values of renamed keys (:data:`RENAMED_KEYS`) to their new names, warning once each."""
    for (section, old), new in RENAMED_KEYS.items():
        given = raw.get(section)
        if not isinstance(given, dict) or old not in given:
            continue
        if new in given:
            raise ConfigError(f"{source}: [{section}] has both {old} and its new name {new}; keep only {new}")
        given[new] = given.pop(old)
        logging.getLogger("pdr-batch").warning("%s: [%s] %s is now called %s; rename it there", source, section, old, new)


def load_config(path: Path | None = None, overrides: dict[str, dict[str, Any]] | None = None) -> Config:
    """Build the effective configuration from the defaults, an optional TOML file and overrides.

    Raises
    ------
    ConfigError
        Unreadable TOML, an unknown table or key, a value of the wrong type, or a value the
        stage's own parameter class rejects.
    """
    raw: dict[str, Any] = {}
    source = "defaults"
    if path is not None:
        path = Path(path)
        try:
            raw = tomllib.loads(read_bytes(path).decode("utf-8"))
        except FileNotFoundError:
            raise ConfigError(f"configuration file {path} does not exist") from None
        except OSError as exc:
            raise ConfigError(f"configuration file {path} cannot be read: {describe_os_error(exc)}") from None
        except UnicodeDecodeError as exc:
            raise ConfigError(f"{path}: not a UTF-8 text file (byte {exc.start}); save it as UTF-8") from None
        except tomllib.TOMLDecodeError as exc:
            raise ConfigError(f"{path}: not valid TOML: {exc}") from None
        source = str(path)
    for section, values in (overrides or {}).items():
        raw.setdefault(section, {}).update(values)
    _renamed(source, raw)
    unknown = sorted(set(raw) - set(SECTIONS))
    if unknown:
        raise ConfigError(
            f"{source}: unknown table(s) {', '.join('[' + u + ']' for u in unknown)}; "
            f"known tables: {', '.join(SECTIONS)}"
        )
    sections: dict[str, Any] = {}
    for name, spec in SECTIONS.items():
        cls = _load_class(spec)
        given = raw.get(name, {})
        if not isinstance(given, dict):
            raise ConfigError(f"{source}: [{name}] must be a table")
        by_name = {f.name: f for f in fields(cls)}
        bad = sorted(set(given) - set(by_name))
        if bad:
            raise ConfigError(
                f"{source}: unknown key(s) {', '.join(bad)} in [{name}]; known keys: {', '.join(by_name)}"
            )
        try:
            kwargs = {k: _coerce(name, by_name[k], v) for k, v in given.items()}
        except ConfigError as exc:
            raise ConfigError(f"{source}: {exc}") from None
        try:
            sections[name] = cls(**kwargs)
        except (TypeError, ValueError, ArithmeticError) as exc:
            raise ConfigError(f"{source}: [{name}]: {exc}") from None
    return Config(sections=sections, source=source)
