"""crowntwin for Python: the digital twin of the 1:7 scale crown-mounted heave compensator.

Rig logs as NumPy arrays with units, runs of scenes and of a model on given inputs, and
``compare``, ``fit`` and ``diagnose`` returning what the command line prints with ``--json``
(the same structures: the library's result serialised and read back). docs/python.md has the
whole API; docs/rig.md the rig, its channels, units and sign convention.

Every rule is the library's: a refused log, model or value raises a ``CrowntwinError``
subclass with the library's message. Long calls release the GIL and stop on Ctrl-C
(``KeyboardInterrupt``).
"""

from __future__ import annotations

import json
import os
import warnings
from typing import Any, Dict, Iterable, List, Mapping, Optional, Sequence, Tuple, Union

import numpy as np

from . import _native
from ._native import (
    CrowntwinError,
    LogError,
    ModelError,
    SceneError,
    SimulationError,
)

__all__ = [
    "CrowntwinError",
    "LogError",
    "ModelError",
    "SceneError",
    "SimulationError",
    "Log",
    "Model",
    "CustomEffect",
    "Run",
    "SceneRun",
    "Replay",
    "load_log",
    "log_from_arrays",
    "channels",
    "run_scene",
    "simulate",
    "replay",
    "compare",
    "fit",
    "diagnose",
    "Result",
    "version",
]

PathLike = Union[str, "os.PathLike[str]"]


def version() -> str:
    """The crowntwin library's version."""
    return _native.version()


def _arr(b: bytes) -> np.ndarray:
    a = np.frombuffer(b, dtype=np.float64).copy()
    return a


def _bytes(name: str, x: Any, n: Optional[int] = None) -> bytes:
    a = np.asarray(x, dtype=np.float64)
    if a.ndim == 0 and n is not None:
        a = np.full(n, float(a))
    if a.ndim != 1:
        raise ValueError(f"{name}: expected a 1-D array, got shape {a.shape}")
    return np.ascontiguousarray(a).tobytes()


def channels() -> List[Tuple[str, str, str]]:
    """The rig-log channels: (name, unit, meaning), time (``t_s``) first."""
    return list(_native.channel_table())


class _Columns:
    """Named arrays with units: ``x["wt002_hook_N"]``, ``x.units``, ``x.names``."""

    t: np.ndarray
    columns: Dict[str, np.ndarray]
    units: Dict[str, str]

    def __getitem__(self, name: str) -> np.ndarray:
        if name == "t_s":
            return self.t
        try:
            return self.columns[name]
        except KeyError:
            raise KeyError(f"{name!r}: no such column (have {', '.join(self.names)})") from None

    def __contains__(self, name: object) -> bool:
        return name == "t_s" or name in self.columns

    def __len__(self) -> int:
        return len(self.t)

    @property
    def names(self) -> List[str]:
        """The column names, time first."""
        return ["t_s"] + list(self.columns)

    def to_pandas(self):
        """A pandas DataFrame indexed by time (``t_s``), the units in ``df.attrs["units"]``.

        Needs pandas (``pip install pandas``)."""
        try:
            import pandas as pd
        except ImportError as e:  # pragma: no cover - depends on the environment
            raise ImportError("to_pandas needs pandas: pip install pandas") from e
        df = pd.DataFrame(dict(self.columns), index=pd.Index(self.t, name="t_s"))
        df.attrs["units"] = dict(self.units)
        return df


class Log(_Columns):
    """A rig log in memory (docs/rig.md §7): ``t`` (s) and the channels present, in the log's
    units (``units``), the file's metadata (``meta``) and its source.

    A channel not measured at a sample (an empty CSV cell, a field missing in a recording)
    is NaN. ``Log`` objects can be given to ``compare``, ``fit``, ``diagnose`` and ``replay``
    wherever a log file can."""

    def __init__(self, d: Mapping[str, Any]):
        self.source: str = d["source"]
        self.meta: Dict[str, str] = dict(d["meta"])
        self.t = _arr(d["t"])
        self.columns = {}
        self.units = {"t_s": "s"}
        self.descriptions: Dict[str, str] = {}
        for name, unit, description, data in d["columns"]:
            self.columns[name] = _arr(data)
            self.units[name] = unit
            self.descriptions[name] = description
        self.unknown: List[str] = list(d.get("unknown", []))

    def __repr__(self) -> str:
        span = f"{self.t[0]:.3f}..{self.t[-1]:.3f} s" if len(self.t) else "empty"
        return f"Log({self.source!r}, {len(self.t)} samples, {span}, {len(self.columns)} channels)"

    def _native(self) -> Dict[str, Any]:
        return {
            "source": self.source,
            "meta": list(self.meta.items()),
            "t": _bytes("t", self.t),
            "columns": {k: _bytes(k, v) for k, v in self.columns.items()},
        }

    def slice(self, t0: float = -np.inf, t1: float = np.inf) -> "Log":
        """The samples with t0 <= t < t1, as a new log (checked as a log file is)."""
        m = (self.t >= t0) & (self.t < t1)
        return log_from_arrays(
            self.t[m],
            {k: v[m] for k, v in self.columns.items()},
            meta=self.meta,
            source=f"{self.source}[{t0:g}:{t1:g}]",
        )


def load_log(path: PathLike, frame: bool = False):
    """Reads a rig log: the PLC logger's CSV, a run's MCAP or a bridge recording (complete or
    cut off). ``frame=True`` gives a pandas DataFrame instead of a ``Log``."""
    log = Log(_native.load_log(os.fspath(path)))
    return log.to_pandas() if frame else log


def log_from_arrays(
    t: Sequence[float],
    columns: Mapping[str, Sequence[float]],
    meta: Optional[Mapping[str, str]] = None,
    source: str = "<arrays>",
) -> Log:
    """A rig log from arrays you hold: ``t`` in s and channels by their log names and units
    (``channels()``; NaN where not measured). Checked as a log file is: time finite and
    increasing, the required columns present, every value plausible."""
    d = {
        "source": source,
        "meta": [(str(k), str(v)) for k, v in (meta or {}).items()],
        "t": _bytes("t", t),
        "columns": {str(k): _bytes(str(k), v) for k, v in columns.items()},
    }
    return Log(_native.check_log(d))


def _log_arg(x: Any) -> Any:
    if isinstance(x, Log):
        return x._native()
    try:
        import pandas as pd  # noqa: F401

        if isinstance(x, pd.DataFrame):
            t = np.asarray(x.index, dtype=np.float64)
            return log_from_arrays(t, {c: x[c].to_numpy() for c in x.columns}, source="<DataFrame>")._native()
    except ImportError:
        pass
    return os.fspath(x)


def _logs_arg(logs: Any) -> List[Any]:
    if isinstance(logs, (str, os.PathLike, Log)) or hasattr(logs, "to_numpy"):
        logs = [logs]
    return [_log_arg(x) for x in logs]


class CustomEffect:
    """A custom effect (a ``[[custom]]`` table of a model file; docs/custom-effects.md):

    >>> CustomEffect("scored_rod", "force", "-k * v * abs(v)", params={"k": "2000 N*s^2/m^2"})

    ``params`` maps each parameter to a value: a number (SI), a string with a unit, or a dict
    ``{"value": ..., "min": ..., "max": ...}``. Further keys of the table (``channel``,
    ``lag``, ``description``, a table term's ``over``/``grid``, ...) go as keyword arguments.
    The library checks it when it is added to a model (``Model.with_custom``)."""

    def __init__(self, name: str, kind: str, expression: Optional[str] = None, params=None, **keys: Any):
        self.table: Dict[str, Any] = {"name": name, "kind": kind}
        if expression is not None:
            self.table["expression"] = expression
        if params:
            self.table["params"] = dict(params)
        self.table.update({k: v for k, v in keys.items() if v is not None})

    @property
    def name(self) -> str:
        return self.table["name"]

    def __repr__(self) -> str:
        return f"CustomEffect({self.table!r})"


class Model:
    """A plant model: the core, effects of the vocabulary (docs/rig.md §6) and custom effects.

    Build one from a model file (``Model.load``), from TOML text (``Model.from_toml``) or
    from effect ids (``Model(effects=["lugre", "orifice"])``), with parameter values as
    keyword arguments: ``params={"core.mass": 420.0}`` or ``core__mass=420.0`` (a double
    underscore for the dot). Values are SI; each is checked against its bounds."""

    def __init__(self, name: str = "core", effects: Iterable[str] = (), params=None, _inner=None, **kw: float):
        self._m = _inner if _inner is not None else _native.Model.new(name, list(effects))
        self.update(params, **kw)

    @classmethod
    def _wrap(cls, inner) -> "Model":
        m = cls.__new__(cls)
        m._m = inner
        return m

    @classmethod
    def load(cls, path: PathLike, params=None, **kw: float) -> "Model":
        """Reads a model file (TOML)."""
        m = cls._wrap(_native.Model.load(os.fspath(path)))
        return m.update(params, **kw)

    @classmethod
    def from_toml(cls, text: str, params=None, **kw: float) -> "Model":
        """Parses model TOML text (as ``fit``'s and ``diagnose``'s ``model_toml``)."""
        m = cls._wrap(_native.Model.parse(text, "<python>"))
        return m.update(params, **kw)

    def update(self, params=None, **kw: float) -> "Model":
        """Sets parameters (``{"lugre.fc": 120.0}``, or ``lugre__fc=120.0``); returns the model."""
        for k, v in dict(params or {}).items():
            self._m.set(k, float(v))
        for k, v in kw.items():
            self._m.set(k.replace("__", "."), float(v))
        return self

    def copy(self) -> "Model":
        return Model._wrap(_native.Model.parse(self._m.to_toml(), self.name))

    @property
    def name(self) -> str:
        return self._m.name

    @name.setter
    def name(self, v: str) -> None:
        self._m.name = v

    @property
    def effects(self) -> List[str]:
        """Effect ids of the vocabulary in the model."""
        return list(self._m.effects)

    @property
    def custom(self) -> List[str]:
        """Names of the model's custom effects."""
        return list(self._m.custom)

    def params(self) -> List[Dict[str, Any]]:
        """Every parameter: name, value (SI), unit, min, max, description."""
        keys = ("name", "value", "unit", "min", "max", "description")
        return [dict(zip(keys, p)) for p in self._m.params()]

    def __getitem__(self, name: str) -> float:
        return self._m.get(name)

    def __setitem__(self, name: str, value: float) -> None:
        self._m.set(name, float(value))

    def add_effect(self, effect_id: str) -> "Model":
        """Adds an effect of the vocabulary at its defaults; returns the model."""
        self._m.add_effect(effect_id)
        return self

    def remove_effect(self, effect_id: str) -> "Model":
        self._m.remove_effect(effect_id)
        return self

    def with_custom(self, *effects: Union[CustomEffect, str, Mapping[str, Any]]) -> "Model":
        """A copy with custom effects added: ``CustomEffect`` objects, dicts of the same keys,
        or ``[[custom]]`` TOML text. Checked as a model file is (names, kinds, expressions,
        units, bounds)."""
        m = self._m
        for e in effects:
            if isinstance(e, str):
                m = m.with_custom_toml(e)
            else:
                table = e.table if isinstance(e, CustomEffect) else dict(e)
                m = m.with_custom_json(json.dumps(table))
        return Model._wrap(m)

    def to_toml(self) -> str:
        """The model file's text."""
        return self._m.to_toml()

    def save(self, path: PathLike) -> None:
        """Writes the model file (never over an existing file: remove it first)."""
        p = os.fspath(path)
        with open(p, "x", encoding="utf-8") as f:
            f.write(self.to_toml())

    def simulate(self, *args, **kw) -> "Run":
        """``simulate(self, ...)``."""
        return simulate(self, *args, **kw)

    def __repr__(self) -> str:
        return repr(self._m)


def _model_arg(m: Any) -> Any:
    if isinstance(m, Model):
        return m._m
    return os.fspath(m)


class Run(_Columns):
    """Outputs of a run: time ``t`` and named arrays with ``units``."""

    def __init__(self, t: np.ndarray, columns: Dict[str, np.ndarray], units: Dict[str, str]):
        self.t = t
        self.columns = columns
        self.units = {"t_s": "s", **units}

    def __repr__(self) -> str:
        return f"Run({len(self.t)} samples, {len(self.columns)} outputs)"


def simulate(
    model: Union[Model, PathLike],
    t: Sequence[float],
    heave: Sequence[float],
    rack_force: Optional[Sequence[float]] = None,
    *,
    torque_setpoint: Optional[Sequence[float]] = None,
    heave_vel: Optional[Sequence[float]] = None,
    heave_acc: Optional[Sequence[float]] = None,
    air_pressure_bar: float = 6.0,
    stroke_m: float = 0.5,
    internal_step: float = 2e-3,
    drive_inertia_kg: float = 0.0,
    hold: bool = False,
    inputs_at: str = "start",
) -> Run:
    """Runs the plant of ``model`` on given inputs at the times ``t`` (s): the platform's
    heave (m, up +) and either the rack force on the crown block (N, up +, as WT001) or the
    motor's torque setpoint (Nm, as the log's ``drive_torque_sp_Nm``, through the drive model).

    This is the FMU's plant (docs/fmu-and-python.md): the inputs at t[k] hold until t[k+1],
    the heave extrapolated with ``heave_vel`` and ``heave_acc`` (default: their finite
    differences of ``heave``; ``hold=True`` holds it), integrated at ``internal_step``. It
    starts at rest with ``air_pressure_bar`` (gauge) and ``stroke_m``. Returns the rig-log
    outputs (``gt001_stroke_m`` ... ``drive_speed_rpm``) and the ``truth.*`` states at every t.

    ``inputs_at="end"``: the inputs at t[k] apply over the step ending at t[k] (those at t[0]
    set the start up), the convention of ``crowntwin fmu --reference``'s ``_in.csv``."""
    if inputs_at not in ("start", "end"):
        raise ValueError(f"inputs_at = {inputs_at!r}: 'start' or 'end'")
    t = np.asarray(t, dtype=np.float64)
    n = len(t)
    heave = np.asarray(heave, dtype=np.float64)
    if (rack_force is None) == (torque_setpoint is None):
        raise ValueError("give either rack_force or torque_setpoint")
    drive = rack_force if torque_setpoint is None else torque_setpoint
    mode = 0 if torque_setpoint is None else 1
    if heave_vel is None:
        heave_vel = np.gradient(heave, t) if n > 1 else np.zeros(n)
    if heave_acc is None:
        heave_acc = np.gradient(np.asarray(heave_vel, dtype=np.float64), t) if n > 1 else np.zeros(n)
    cols = _native.simulate(
        _model_arg(model),
        _bytes("t", t),
        _bytes("heave", heave),
        _bytes("heave_vel", heave_vel, n),
        _bytes("heave_acc", heave_acc, n),
        _bytes("rack_force" if mode == 0 else "torque_setpoint", drive, n),
        mode,
        float(air_pressure_bar) * 1e5,
        float(stroke_m),
        float(internal_step),
        float(drive_inertia_kg),
        bool(hold),
        inputs_at == "end",
    )
    names = _native.simulate_outputs()
    return Run(t.copy(), {k: _arr(b) for (k, _), b in zip(names, cols)}, dict(names))


class SceneRun:
    """A scene's run, as ``crowntwin run`` makes it: ``log`` (the rig log the PLC Log
    recorded), ``truth`` and ``control`` (the ``/sim/truth`` and ``/control`` topics),
    ``summary`` (summary.json's figures) and ``alarms``."""

    def __init__(self, d: Mapping[str, Any]):
        self.log = Log(d["log"])
        self.truth = _topic(d["truth"])
        self.control = _topic(d["control"])
        self.summary: Dict[str, Any] = json.loads(d["summary"])
        self.alarms: List[str] = list(d["alarms"])

    def __repr__(self) -> str:
        return f"SceneRun({self.summary.get('scene')!r}, {len(self.log)} samples)"


def _topic(d: Mapping[str, Any]) -> Run:
    cols, units = {}, {}
    for name, unit, data in d["columns"]:
        cols[name] = _arr(data)
        units[name] = unit
    return Run(_arr(d["t"]), cols, units)


def run_scene(
    scene: Optional[PathLike] = None,
    *,
    text: Optional[str] = None,
    base_dir: Optional[PathLike] = None,
    seconds: Optional[float] = None,
) -> SceneRun:
    """Runs a scene as ``crowntwin run SCENE`` does (the reduced plant, the scene's
    controller): a scene file, or scene TOML ``text`` (its relative paths from ``base_dir``),
    or the default scene. ``seconds`` shortens (or lengthens) the scene's duration."""
    d = _native.run_scene(
        os.fspath(scene) if scene is not None else None,
        text,
        os.fspath(base_dir) if base_dir is not None else None,
        seconds,
    )
    return SceneRun(d)


class Replay(_Columns):
    """A log replayed through a model (as ``compare`` does): the model's outputs at the
    log's times, and the measured ones from the log."""

    def __init__(self, d: Mapping[str, Any]):
        self.name: str = d["name"]
        self.t = _arr(d["t"])
        self.columns, self.units = {}, {"t_s": "s"}
        for name, unit, data in d["columns"]:
            self.columns[name] = _arr(data)
            self.units[name] = unit
        self.diverged: bool = d["diverged"]
        self.cause: Optional[str] = d["cause"]

    def __repr__(self) -> str:
        return f"Replay({self.name!r}, {len(self.t)} samples)"


def replay(model: Union[Model, PathLike], logs: Any) -> List[Replay]:
    """Each log replayed through ``model`` without fitting (the heave command and WT001 in,
    the hookload, pressures, stroke and WOB out), as ``compare`` replays it."""
    return [Replay(d) for d in _native.replay(_model_arg(model), _logs_arg(logs))]


class Result(dict):
    """A result as ``--json`` prints it (a dict), with the model it produced as ``.model``
    (and a diagnosis's fitted starting model as ``.start_model``)."""

    model: Optional[Model] = None
    start_model: Optional[Model] = None


def _result(text: str, notes: Sequence[str] = (), model=None, start_model=None) -> Result:
    for n in notes:
        warnings.warn(n, stacklevel=3)
    r = Result(json.loads(text))
    if model is not None:
        r.model = Model._wrap(model)
    if start_model is not None:
        r.start_model = Model._wrap(start_model)
    return r


def compare(logs: Any, model: Union[Model, PathLike]) -> Result:
    """Replays ``logs`` (paths, ``Log`` objects or DataFrames) through ``model`` without
    fitting and measures where it fails: ``crowntwin compare --json``'s structure (model,
    logs, metrics per experiment and pooled, per segment, channel and regime)."""
    text, notes = _native.compare(_model_arg(model), _logs_arg(logs))
    return _result(text, notes)


def fit(
    logs: Any,
    model: Union[Model, PathLike],
    params: Optional[Sequence[str]] = None,
    custom_only: bool = False,
) -> Result:
    """Fits ``model``'s parameters to ``logs``: those named in ``params`` from the model's
    values, or (default) its identifiable ones from a first guess out of the logs, or with
    ``custom_only`` its custom terms'. ``crowntwin fit --json``'s structure (estimates with
    standard errors, correlation, warnings, held-out RMS); the fitted model as ``.model``.
    A fit that diverges on a log or has no finite held-out error raises SimulationError."""
    text, m, notes = _native.fit(
        _model_arg(model), _logs_arg(logs), list(params) if params is not None else None, custom_only
    )
    return _result(text, notes, m)


def diagnose(
    logs: Any,
    effects: Optional[Iterable[str]] = None,
    model: Union[Model, PathLike, None] = None,
    discover: bool = True,
) -> Result:
    """Finds the effect a model is missing, from the effect ids ``effects`` (values guessed
    from the logs) or from ``model`` as it is; ``discover=False`` leaves out the search for
    physics outside the vocabulary. ``crowntwin diagnose --json``'s structure (baseline,
    candidates, rounds, evidence, verdict with the unexplained part and its proposal and
    ``model_toml``, final fit); the final model as ``.model``, the fitted start as
    ``.start_model``."""
    text, start, final, notes = _native.diagnose(
        _logs_arg(logs),
        list(effects) if effects is not None else None,
        _model_arg(model) if model is not None else None,
        discover,
    )
    return _result(text, notes, final, start)
