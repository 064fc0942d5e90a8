"""The Python package `crowntwin` against the command line it wraps.

Run from the repository root with the package installed (`pip install ./python`) and
CROWNTWIN_BIN naming the crowntwin binary (.ci/python.sh does both):

    python -m pytest tests/python/test_package.py

- logs: a CSV log's arrays equal the file's numbers, an MCAP run's equal what `crowntwin run`
  wrote beside it in CSV (to the CSV's decimals), and arrays built in Python are checked as
  files are (bad time, bad value, missing column);
- runs: `run_scene` gives exactly the rig log `crowntwin run` records in MCAP for the same
  scene; `simulate` on the inputs of `crowntwin fmu --reference` gives its reference outputs;
- models: built from TOML, from effect ids and keyword arguments, with a custom effect; a value
  out of bounds, an unknown parameter, a bad expression raise ModelError with the library's
  message;
- compare, fit and diagnose return what `--json` prints, structure and values;
- long calls release the GIL and stop on Ctrl-C.
"""

import json
import os
import signal
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np
import pytest

import crowntwin as ct

ROOT = Path(__file__).resolve().parents[2]
DATA = ROOT.parent / "shared" / "data"
BIN = os.environ.get("CROWNTWIN_BIN", str(ROOT / "target" / "release" / "crowntwin"))
THESIS = ROOT / "scenes" / "models" / "thesis.toml"
APRIL = DATA / "rig" / "april"


def cli(*args, cwd=ROOT):
    r = subprocess.run([BIN, *map(str, args)], cwd=cwd, capture_output=True, text=True)
    if r.returncode != 0:
        raise AssertionError(f"crowntwin {' '.join(map(str, args))} failed:\n{r.stderr}")
    return r.stdout


def read_csv_log(path):
    """The numbers of a rig-log CSV, parsed here without the library."""
    names, rows = None, []
    for line in Path(path).read_text().splitlines():
        if not line.strip() or line.startswith("#"):
            continue
        fields = line.split(",")
        if names is None:
            names = [f.strip() for f in fields]
            continue
        rows.append([float(f) if f.strip() else np.nan for f in fields])
    a = np.array(rows)
    return {n: a[:, i] for i, n in enumerate(names)}


def short_scene(tmp, seconds, base="follow_wave2_6bar_rubber"):
    text = (ROOT / "scenes" / "thesis" / f"{base}.toml").read_text()
    text = text.replace('model = "../models/', f'model = "{ROOT}/scenes/models/')
    lines = [f"duration_s = {seconds}" if l.startswith("duration_s") else l for l in text.splitlines()]
    p = Path(tmp) / f"{base}_{seconds}s.toml"
    p.write_text("\n".join(lines) + "\n")
    return p


# ---------------------------------------------------------------------------------------------
# Logs


def test_csv_log_arrays_equal_the_file():
    path = APRIL / "passive_wave2_6bar.csv"
    log = ct.load_log(path)
    ref = read_csv_log(path)
    assert np.array_equal(log.t, ref["t_s"])
    for name in ref:
        if name == "t_s":
            continue
        np.testing.assert_array_equal(log[name], ref[name], err_msg=name)
    units = {n: u for n, u, _ in ct.channels()}
    assert log.units == {n: units[n] for n in log.names}
    assert log.units["wt002_hook_N"] == "N" and log.units["pt001_air_bar"] == "bar"
    assert "air_pressure" in " ".join(log.meta) or log.meta, log.meta
    assert log["wt002_hook_N"].dtype == np.float64


def test_log_as_dataframe():
    pd = pytest.importorskip("pandas")
    df = ct.load_log(APRIL / "passive_wave1_6bar.csv", frame=True)
    log = ct.load_log(APRIL / "passive_wave1_6bar.csv")
    assert isinstance(df, pd.DataFrame)
    assert list(df.columns) == log.names[1:]
    np.testing.assert_array_equal(df.index.to_numpy(), log.t)
    assert df.attrs["units"]["wt001_rack_N"] == "N"


def test_mcap_run_log_equals_its_csv(tmp_path):
    scene = short_scene(tmp_path, 6)
    out = tmp_path / "run"
    cli("run", scene, "--out", out)
    mcap = ct.load_log(out / "run.mcap")
    csv = read_csv_log(out / "run.csv")
    assert np.allclose(mcap.t, csv["t_s"], rtol=0, atol=1e-4)
    for name in mcap.columns:
        decimals = 5 if name.endswith("_m") or name.endswith("_mps") else 4
        tol = 0.51 * 10.0 ** -min(decimals, 1 if name.endswith("_N") or name.endswith("_rpm") else decimals)
        np.testing.assert_allclose(mcap[name], csv[name], rtol=0, atol=max(tol, 1e-4), err_msg=name)


def test_log_from_arrays_checked_as_a_file():
    log = ct.load_log(APRIL / "passive_wave1_6bar.csv")
    cols = dict(log.columns)
    again = ct.log_from_arrays(log.t, cols, meta=log.meta)
    assert np.array_equal(again["wt002_hook_N"], log["wt002_hook_N"])
    t = log.t.copy()
    t[10] = t[9]
    with pytest.raises(ct.LogError, match=r"time goes backwards or repeats at sample 10"):
        ct.log_from_arrays(t, cols)
    bad = dict(cols)
    bad["wt001_rack_N"] = cols["wt001_rack_N"].copy()
    bad["wt001_rack_N"][5] = 1e9
    with pytest.raises(ct.LogError, match=r"wt001_rack_N.*not a rig measurement"):
        ct.log_from_arrays(log.t, bad)
    missing = {k: v for k, v in cols.items() if k != "pt001_air_bar"}
    with pytest.raises(ct.LogError, match=r"missing required column 'pt001_air_bar'"):
        ct.log_from_arrays(log.t, missing)
    with pytest.raises(ct.LogError, match=r"'hook' is no rig-log channel"):
        ct.log_from_arrays(log.t, {**cols, "hook": cols["wt002_hook_N"]})
    with pytest.raises(ct.LogError, match=r"has 3 values for"):
        ct.log_from_arrays(log.t, {**cols, "wt003_wob_N": [1.0, 2.0, 3.0]})


def test_unreadable_log_names_the_file(tmp_path):
    with pytest.raises(ct.LogError, match="nope.csv"):
        ct.load_log(tmp_path / "nope.csv")
    p = tmp_path / "broken.csv"
    p.write_text("t_s,heave_cmd_m\n0.0,abc\n")
    with pytest.raises(ct.LogError, match=r"broken.csv"):
        ct.load_log(p)
    assert issubclass(ct.LogError, ct.CrowntwinError) and issubclass(ct.CrowntwinError, Exception)


# ---------------------------------------------------------------------------------------------
# Runs


def test_run_scene_equals_the_cli_run(tmp_path):
    scene = short_scene(tmp_path, 8)
    out = tmp_path / "run"
    cli("run", scene, "--out", out)
    cli_log = ct.load_log(out / "run.mcap")
    run = ct.run_scene(scene)
    assert np.array_equal(run.log.t, cli_log.t)
    assert run.log.names == cli_log.names
    for name in cli_log.columns:
        assert np.array_equal(run.log[name], cli_log[name], equal_nan=True), name
    summary = json.loads((out / "summary.json").read_text())
    for key in ("hookload_mean_N", "hookload_rms_N", "samples", "controller"):
        assert run.summary[key] == summary[key], key
    assert "hook_true_N" in run.truth and len(run.truth) > 0


def test_run_scene_text_and_seconds(tmp_path):
    text = short_scene(tmp_path, 30).read_text()
    run = ct.run_scene(text=text, seconds=3)
    assert run.log.t[-1] <= 3.0 + 1e-9 and run.log.t[-1] > 2.5
    with pytest.raises(ValueError, match="seconds = -1"):
        ct.run_scene(text=text, seconds=-1)
    with pytest.raises(ct.SceneError):
        ct.run_scene(text="[scene]\nname = 3\n")


def test_simulate_equals_the_fmu_reference(tmp_path):
    out = tmp_path / "rig.fmu"
    cli("fmu", "--model", THESIS, "--out", out, "--reference", APRIL / "passive_wave3_7bar.csv", "--seconds", 5)
    inp = np.genfromtxt(tmp_path / "rig_in.csv", delimiter=",", names=True)
    ref = np.genfromtxt(tmp_path / "rig_ref.csv", delimiter=",", names=True)
    par = json.loads((tmp_path / "rig_par.json").read_text())
    par = par["parameters"]
    run = ct.simulate(
        ct.Model.load(THESIS),
        inp["time"],
        inp["heave_m"],
        rack_force=inp["rack_force_N"],
        heave_vel=inp["heave_vel_mps"],
        heave_acc=inp["heave_acc_mps2"],
        air_pressure_bar=par["setup.air_pressure"] / 1e5,
        stroke_m=par["setup.stroke"],
        internal_step=par["internal_step"],
        hold=bool(par["hold_inputs"]),
        inputs_at="end",
    )
    compared = 0
    for name in ref.dtype.names:
        if name == "time":
            continue
        key = name.replace("truth", "truth.", 1) if name.startswith("truth") else name
        a, b = run[key], ref[name]
        scale = max(np.max(np.abs(b)), 1e-12)
        assert np.max(np.abs(a - b)) <= 1e-9 * scale, key
        compared += 1
    assert compared == len(ref.dtype.names) - 1 >= 19


def test_simulate_bad_inputs():
    model = ct.Model.load(THESIS)
    t = np.arange(0, 1, 0.01)
    z = 0.05 * np.sin(t)
    with pytest.raises(ct.SimulationError, match=r"heave.*not a finite number"):
        ct.simulate(model, t, np.where(t > 0.5, np.nan, z), rack_force=0.0)
    with pytest.raises(ValueError, match="t must increase"):
        ct.simulate(model, t[::-1], z, rack_force=0.0)
    with pytest.raises(ValueError, match="either rack_force or torque_setpoint"):
        ct.simulate(model, t, z)
    with pytest.raises(ct.SimulationError, match=r"setup.air_pressure"):
        ct.simulate(model, t, z, rack_force=0.0, air_pressure_bar=-3)


# ---------------------------------------------------------------------------------------------
# Models


def test_model_building():
    m = ct.Model(effects=["lugre", "orifice"], core__mass=300.0)
    assert m.effects == ["lugre", "orifice"]
    assert m["core.mass"] == 300.0
    names = [p["name"] for p in m.params()]
    assert {"core.mass", "lugre.fc", "orifice.ko"} <= set(names)
    p = next(p for p in m.params() if p["name"] == "core.mass")
    assert p["unit"] and p["min"] < 300.0 < p["max"] and p["description"]
    again = ct.Model.from_toml(m.to_toml())
    assert again.to_toml() == m.to_toml()
    with pytest.raises(ct.ModelError, match=r"core.mass"):
        m["core.mass"] = -1.0
    assert m["core.mass"] == 300.0
    with pytest.raises(ct.ModelError, match=r"no parameter 'nope'"):
        m["core.nope"] = 1.0
    with pytest.raises(ct.ModelError, match=r"lugre.*coulomb_friction|coulomb_friction.*lugre"):
        m.add_effect("coulomb_friction")
    with pytest.raises(ct.ModelError):
        ct.Model(effects=["no_such_effect"])


def test_custom_effect():
    base = ct.Model.load(THESIS)
    e = ct.CustomEffect("scored_rod", "force", "-k * v * abs(v)", params={"k": "2000 N*s^2/m^2"})
    m = base.with_custom(e)
    assert m.custom == ["scored_rod"] and base.custom == []
    assert m["scored_rod.k"] == 2000.0
    s = ct.CustomEffect(
        "hook_cell",
        "sensor",
        "x * (1 + gain)",
        params={"gain": {"value": 0.02, "min": -0.2, "max": 0.2}},
        channel="wt002_hook_N",
    )
    m2 = m.with_custom(s)
    assert m2.custom == ["scored_rod", "hook_cell"]
    assert "hook_cell" in m2.to_toml()
    with pytest.raises(ct.ModelError, match=r"gain"):
        m2["hook_cell.gain"] = 0.5
    with pytest.raises(ct.ModelError, match=r"scored_rod"):
        m.with_custom(e)  # the same name twice
    with pytest.raises(ct.ModelError, match=r"bad_term"):
        base.with_custom(ct.CustomEffect("bad_term", "force", "k * (v", params={"k": 1.0}))
    with pytest.raises(ct.ModelError, match=r"undefined|unknown|not defined|q"):
        base.with_custom(ct.CustomEffect("unknown_var", "force", "q * v"))
    toml_text = '[[custom]]\nname = "drag"\nkind = "force"\nexpression = "-c * v"\nparams = { c = "5 N*s/m" }\n'
    assert base.with_custom(toml_text)["drag.c"] == 5.0


def test_replay_follows_the_log():
    model = ct.Model.load(THESIS)
    log = ct.load_log(APRIL / "passive_wave2_6bar.csv")
    (r,) = ct.replay(model, log)
    assert not r.diverged
    assert np.array_equal(r.t, log.t)
    assert set(r.columns) == {"wt002_hook_N", "pt001_air_bar", "pt002_fluid_bar", "gt001_stroke_m", "wt003_wob_N"}
    # The thesis model follows the passive stroke within centimetres.
    assert np.sqrt(np.mean((r["gt001_stroke_m"] - log["gt001_stroke_m"]) ** 2)) < 0.05
    (by_path,) = ct.replay(THESIS, APRIL / "passive_wave2_6bar.csv")
    assert np.array_equal(by_path["wt002_hook_N"], r["wt002_hook_N"])
    with pytest.raises(ct.LogError, match="same"):
        ct.replay(model, [log, APRIL / "passive_wave2_6bar.csv"])


# ---------------------------------------------------------------------------------------------
# The GIL and Ctrl-C


def test_long_calls_release_the_gil(tmp_path):
    scene = short_scene(tmp_path, 40)
    ticks = []
    done = threading.Event()

    def tick():
        while not done.is_set():
            ticks.append(time.monotonic())
            time.sleep(0.005)

    th = threading.Thread(target=tick)
    th.start()
    time.sleep(0.02)
    t0 = time.monotonic()
    ct.run_scene(scene)
    t1 = time.monotonic()
    done.set()
    th.join()
    inside = [x for x in ticks if t0 < x < t1]
    # With the GIL held through the run the other thread could not have ticked during it.
    assert len(inside) >= 2


def interrupted_after(seconds, call):
    timer = threading.Timer(seconds, lambda: os.kill(os.getpid(), signal.SIGINT))
    timer.start()
    try:
        with pytest.raises(KeyboardInterrupt):
            call()
    finally:
        timer.cancel()


def test_ctrl_c_interrupts(tmp_path):
    # An hour of simulated rig and a diagnosis: neither ends within the half second.
    scene = short_scene(tmp_path, 3600)
    interrupted_after(0.5, lambda: ct.run_scene(scene, seconds=3600))
    logs = sorted((DATA / "diagnosis" / "demo_hysteresis").glob("*.csv"))
    interrupted_after(0.5, lambda: ct.diagnose(logs, effects=["coulomb_friction"]))
    # The package is usable after an interrupt.
    assert len(ct.load_log(APRIL / "passive_wave1_6bar.csv")) > 0


# ---------------------------------------------------------------------------------------------
# compare, fit, diagnose: the structures --json prints


def _drop(x, keys=("wall_seconds",)):
    """The structure without the wall times (which differ between two runs)."""
    if isinstance(x, dict):
        return {k: _drop(v, keys) for k, v in x.items() if k not in keys}
    if isinstance(x, list):
        return [_drop(v, keys) for v in x]
    return x


REL_LOGS = ["../shared/data/rig/april/passive_wave2_6bar.csv", "../shared/data/rig/april/passive_wave1_7bar.csv"]
REL_MODEL = "scenes/models/thesis.toml"


def test_compare_is_the_cli_json(monkeypatch):
    monkeypatch.chdir(ROOT)
    want = json.loads(cli("compare", *REL_LOGS, "--model", REL_MODEL, "--json"))
    got = ct.compare(REL_LOGS, REL_MODEL)
    assert got == want
    # The same logs as arrays and the same model as an object: the same metrics.
    again = ct.compare([ct.load_log(p) for p in REL_LOGS], ct.Model.load(REL_MODEL))
    assert again["metrics"] == want["metrics"]
    assert again["logs"] == want["logs"]


def test_fit_is_the_cli_json(tmp_path, monkeypatch):
    monkeypatch.chdir(ROOT)
    out = tmp_path / "fitted.toml"
    want = json.loads(cli("fit", REL_LOGS[0], "--model", REL_MODEL, "--params", "core.mass,lugre.fc", "--out", out, "--json"))
    got = ct.fit(REL_LOGS[0], REL_MODEL, params=["core.mass", "lugre.fc"])
    assert _drop(got) == _drop(want)
    assert got.model.to_toml() == out.read_text()
    assert got.model["core.mass"] == next(e["value"] for e in got["fit"]["estimates"] if e["name"] == "core.mass")
    with pytest.raises(ct.ModelError, match="nope"):
        ct.fit(REL_LOGS[0], REL_MODEL, params=["core.nope"])


def test_diagnose_is_the_cli_json(monkeypatch):
    monkeypatch.chdir(ROOT)
    logs = sorted(str(p.relative_to(ROOT.parent).as_posix()) for p in (DATA / "diagnosis" / "demo_hysteresis").glob("*.csv"))
    logs = ["../" + p for p in logs]
    effects = "coulomb_friction,viscous_friction,orifice,equalizer,string_compliance"
    want = json.loads(cli("diagnose", *logs, "--effects", effects, "--json"))
    got = ct.diagnose(logs, effects=effects.split(","))
    assert _drop(got) == _drop(want)
    assert got["verdict"]["missing"] == ["lugre"]
    for key in ("verdict", "candidates", "evidence", "final_fit", "baseline"):
        assert key in got
    u = got["verdict"]["unexplained"]
    assert {"significant", "structured", "signature", "proposal", "model_toml"} <= set(u)
    assert "lugre" in got.model.effects and got.start_model.effects == effects.split(",")
    with pytest.raises(ct.ModelError, match="no_such_effect"):
        ct.diagnose(logs, effects=["no_such_effect"])


def test_use_cases_refuse_bad_input(tmp_path):
    # 8 s of a log: too short for the block test, the library's thin-evidence refusal.
    short = ct.load_log(APRIL / "passive_wave2_6bar.csv").slice(0.0, 8.0)
    with pytest.raises(ct.CrowntwinError, match="not enough data"):
        ct.diagnose(short, effects=["coulomb_friction"])
    with pytest.raises(ct.LogError, match="nope.csv"):
        ct.compare([tmp_path / "nope.csv"], THESIS)
    with pytest.raises(ct.ModelError, match="nope.toml"):
        ct.compare([APRIL / "passive_wave2_6bar.csv"], tmp_path / "nope.toml")
    log = ct.load_log(APRIL / "passive_wave2_6bar.csv")
    with pytest.raises(ct.LogError, match="same"):
        ct.compare([log, APRIL / "passive_wave2_6bar.csv"], THESIS)
