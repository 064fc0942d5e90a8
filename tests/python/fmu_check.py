#!/usr/bin/env python3
"""The crowntwin FMU through FMPy, an independent FMI 2.0 importer.

    fmu_check.py exact FMU DIR STEM        FMPy validates the FMU; driven through FMPy's FMI 2.0
                                           calls with DIR/STEM_in.csv (and the parameters of
                                           DIR/STEM_par.json), every output at every step must
                                           equal DIR/STEM_ref.csv (crowntwin's own stepping of
                                           the plant) to 1e-9 relative.
    fmu_check.py passive FMU DIR STEM THESIS_N
                                           fmpy.simulate_fmu on the scene's inputs: the hookload
                                           RMS after the ramp within 25 % of Table 7.2's THESIS_N
                                           (the tolerance of tests/thesis_passive.rs).
    fmu_check.py api FMU                   two instances in one process, a reset, FMU states, a
                                           bad parameter, a non-finite input, a diverging plant:
                                           fmi2Error with a message to the logger, no crash, the
                                           instance usable after fmi2Reset.
    fmu_check.py tunable FMU SENSOR FORCE  the model's tunable parameters changed between steps
                                           (SENSOR a sensor term's offset, FORCE a force term's
                                           coefficient): declared tunable, the core fixed; a
                                           change has no effect before it and the effect of a run
                                           with that value after it; a bad value is fmi2Error and
                                           the instance goes on with the old one.
"""

import json
import math
import sys

import numpy as np
from fmpy import extract, read_model_description, simulate_fmu
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import (
    FMU2Slave,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
    fmi2CallbackAllocateMemoryTYPE,
    fmi2CallbackFreeMemoryTYPE,
)
from fmpy.validation import validate_fmu

REL = 1e-9


def read_csv(path):
    with open(path) as f:
        names = f.readline().strip().split(",")
    data = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    return names, data


def load(fmu):
    problems = validate_fmu(fmu)
    if problems:
        sys.exit("FMPy's validation of %s:\n  %s" % (fmu, "\n  ".join(problems)))
    md = read_model_description(fmu, validate=True)
    return md, extract(fmu), {v.name: v for v in md.modelVariables}


class Logged:
    """Callbacks whose logger keeps the messages (FMPy's proxy formats the C varargs)."""

    def __init__(self):
        from ctypes import CDLL, c_void_p, c_size_t
        from ctypes.util import find_library

        self.messages = []
        libc = CDLL(find_library("c"))
        libc.calloc.restype = c_void_p
        libc.calloc.argtypes = [c_size_t, c_size_t]
        libc.free.argtypes = [c_void_p]

        def logger(env, name, status, category, message):
            self.messages.append((status, message.decode("utf-8", "replace")))

        self.cb = fmi2CallbackFunctions()
        self.cb.logger = fmi2CallbackLoggerTYPE(logger)
        self.cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(libc.calloc)
        self.cb.freeMemory = fmi2CallbackFreeMemoryTYPE(libc.free)
        try:
            from ctypes import byref

            from fmpy.logging import addLoggerProxy

            addLoggerProxy(byref(self.cb))
        except Exception as e:  # the proxy is FMPy's; without it messages arrive unformatted
            print("note: no FMPy logger proxy (%s)" % e)

    def last(self):
        return self.messages[-1][1] if self.messages else ""


def slave(md, unzipdir, name, logged):
    s = FMU2Slave(
        guid=md.guid,
        unzipDirectory=unzipdir,
        modelIdentifier=md.coSimulation.modelIdentifier,
        instanceName=name,
    )
    s.instantiate(callbacks=logged.cb)
    return s


def set_param(s, var, value):
    if var.type == "Real":
        s.setReal([var.valueReference], [float(value)])
    elif var.type == "Integer":
        s.setInteger([var.valueReference], [int(value)])
    else:
        s.setBoolean([var.valueReference], [bool(value)])


def exact(fmu, d, stem):
    md, unzipdir, vars = load(fmu)
    in_names, inp = read_csv("%s/%s_in.csv" % (d, stem))
    out_names, ref = read_csv("%s/%s_ref.csv" % (d, stem))
    with open("%s/%s_par.json" % (d, stem)) as f:
        par = json.load(f)
    assert par["diverged"] is None, par["diverged"]
    in_vr = [vars[n].valueReference for n in in_names[1:]]
    out_vr = [vars[n].valueReference for n in out_names[1:]]
    logged = Logged()
    s = slave(md, unzipdir, "exact", logged)
    t = inp[:, 0]
    s.setupExperiment(startTime=t[0])
    s.enterInitializationMode()
    for name, value in par["parameters"].items():
        set_param(s, vars[name], value)
    s.setReal(in_vr, list(inp[0, 1:]))
    s.exitInitializationMode()
    worst, where = 0.0, None
    # The scale under which a value counts as zero: 1e-9 of the channel's range in the trace.
    floor = np.maximum(np.abs(ref[:, 1:]).max(axis=0), 1e-12) * 1e-9
    for k in range(len(t)):
        if k > 0:
            s.setReal(in_vr, list(inp[k, 1:]))
            s.doStep(currentCommunicationPoint=t[k - 1], communicationStepSize=t[k] - t[k - 1])
        got = np.array(s.getReal(out_vr))
        want = ref[k, 1:]
        err = np.abs(got - want) / np.maximum(np.maximum(np.abs(got), np.abs(want)), floor)
        j = int(np.argmax(err))
        if err[j] > worst:
            worst, where = float(err[j]), (t[k], out_names[1 + j], got[j], want[j])
    s.terminate()
    s.freeInstance()
    print("%s: %d steps of %s, largest relative difference %.3g %s" % (fmu, len(t) - 1, stem, worst, where or ""))
    if not worst <= REL:
        sys.exit("FMU and crowntwin differ by more than %g relative: %s" % (REL, where))


def passive(fmu, d, stem, thesis_n):
    md, unzipdir, vars = load(fmu)
    in_names, inp = read_csv("%s/%s_in.csv" % (d, stem))
    with open("%s/%s_par.json" % (d, stem)) as f:
        par = json.load(f)
    params = dict(par["parameters"])
    # What an importer does: inputs interpolated at its communication points, the heave
    # extrapolated by the FMU between them.
    params["hold_inputs"] = False
    step = params["internal_step"]
    signals = np.zeros(len(inp), dtype=[("time", np.float64)] + [(n, np.float64) for n in in_names[1:]])
    for k, n in enumerate(in_names):
        signals[n] = inp[:, k]
    res = simulate_fmu(
        fmu,
        start_time=inp[0, 0],
        stop_time=inp[-1, 0],
        step_size=step,
        output_interval=step,
        start_values={k: (bool(v) if k == "hold_inputs" else int(v) if k == "input_mode" else v) for k, v in params.items()},
        input=signals,
        output=["wt002_hook_N"],
        validate=True,
    )
    ramp = par.get("ramp_s", 0.0)
    hook = res["wt002_hook_N"][res["time"] >= ramp]
    rms = float(np.std(hook))
    print("%s: hookload RMS %.0f N after the %g s ramp (Table 7.2: %g N)" % (stem, rms, ramp, thesis_n))
    if not abs(rms - thesis_n) <= 0.25 * thesis_n:
        sys.exit("%s: hookload RMS %.0f N is not within 25 %% of Table 7.2's %g N" % (stem, rms, thesis_n))


def expect_error(what, call, logged, needle):
    n = len(logged.messages)
    try:
        call()
    except FMICallException as e:
        if "error" not in str(e):
            sys.exit("%s: expected fmi2Error, got %s" % (what, e))
        msg = " | ".join(m for _, m in logged.messages[n:])
        if needle not in msg:
            sys.exit("%s: the logger got %r, expected a message naming %r" % (what, msg, needle))
        print("%s: fmi2Error, logged: %s" % (what, msg))
        return
    sys.exit("%s: expected fmi2Error, the call succeeded" % what)


def api(fmu):
    md, unzipdir, vars = load(fmu)
    vr = {n: v.valueReference for n, v in vars.items()}
    logged = Logged()
    a = slave(md, unzipdir, "a", logged)
    b = slave(md, unzipdir, "b", logged)
    outs = [vr[n] for n in ("gt001_stroke_m", "wt002_hook_N", "pt001_air_bar")]

    def start(s, pressure):
        s.setupExperiment(startTime=0.0)
        s.enterInitializationMode()
        s.setReal([vr["setup.air_pressure"]], [pressure])
        s.exitInitializationMode()

    def run(s, n, t=0.0, h=0.01):
        for k in range(n):
            s.setReal([vr["heave_m"], vr["heave_vel_mps"]], [0.05 * math.sin(t), 0.05 * math.cos(t)])
            s.doStep(currentCommunicationPoint=t, communicationStepSize=h)
            t += h
        return t

    # Two instances, different set-ups, stepped interleaved: each as if alone.
    start(a, 6e5)
    start(b, 7e5)
    ta = tb = 0.0
    for _ in range(50):
        ta = run(a, 1, ta)
        tb = run(b, 1, tb)
    ya, yb = a.getReal(outs), b.getReal(outs)
    c = slave(md, unzipdir, "c", logged)
    start(c, 6e5)
    run(c, 50)
    assert c.getReal(outs) == ya, (c.getReal(outs), ya)
    assert abs(yb[2] - ya[2]) > 0.5, "the 7 bar instance must differ: %s %s" % (ya, yb)
    print("two instances interleaved: each equals a lone run (%s)" % ya)

    # FMU state: save, go on, restore, redo: the same outputs.
    st = a.getFMUstate()
    t1 = run(a, 20, ta)
    y1 = a.getReal(outs)
    a.setFMUstate(st)
    run(a, 20, ta)
    assert a.getReal(outs) == y1
    a.freeFMUstate(st)
    print("FMU state restored: the same 20 steps again")

    # A bad parameter: refused with a message, the value kept.
    c.reset()
    mass = vr["core.mass"]
    before = c.getReal([mass])
    expect_error("core.mass = -1", lambda: c.setReal([mass], [-1.0]), logged, "core.mass")
    assert c.getReal([mass]) == before
    expect_error("input_mode = 5", lambda: c.setInteger([vr["input_mode"]], [5]), logged, "input_mode")
    # A parameter after initialisation.
    start(c, 6e5)
    expect_error("core.mass in step mode", lambda: c.setReal([mass], [200.0]), logged, "before initialisation")
    # A non-finite input.
    expect_error("heave_m = NaN", lambda: c.setReal([vr["heave_m"]], [float("nan")]), logged, "heave_m")
    # A communication point that is not the instance's.
    expect_error("doStep from the wrong time", lambda: c.doStep(5.0, 0.01), logged, "instance is at")
    t_c = run(c, 10)

    # A diverging plant: fmi2Error, the instance failed until reset, then usable again.
    c.setReal([vr["rack_force_N"]], [1e300])

    def diverge():
        t = c_time[0]
        for _ in range(2000):
            c.doStep(t, 0.01)
            t += 0.01

    c_time = [t_c]
    expect_error("rack force 1e300 N", diverge, logged, "diverged")
    c.reset()
    start(c, 6e5)
    run(c, 50)
    assert c.getReal(outs) == ya, "after reset the instance runs as a fresh one"
    print("after fmi2Reset the instance runs as a fresh one")

    # Output variables are not settable.
    expect_error("set an output", lambda: c.setReal([vr["wt002_hook_N"]], [1.0]), logged, "an output")
    for s in (a, b, c):
        s.terminate()
        s.freeInstance()
    print("api: ok")


def tunable(fmu, sensor, force):
    md, unzipdir, vars = load(fmu)
    vr = {n: v.valueReference for n, v in vars.items()}
    for name in (sensor, force):
        v = vars[name]
        assert (v.causality, v.variability) == ("parameter", "tunable"), (name, v.causality, v.variability)
    for name in ("core.mass", "setup.air_pressure", "internal_step"):
        assert vars[name].variability == "fixed", (name, vars[name].variability)
    outs = [v.valueReference for v in md.modelVariables if v.causality == "output"]
    names = [v.name for v in md.modelVariables if v.causality == "output"]
    truth = [k for k, n in enumerate(names) if n.startswith("truth.")]
    logged = Logged()
    h, n0, n1 = 0.01, 100, 300

    def trace(name, changes=(), start_values=()):
        """Outputs after every step; `changes`: (step, variable, value) set before that step."""
        s = slave(md, unzipdir, name, logged)
        s.setupExperiment(startTime=0.0)
        s.enterInitializationMode()
        for var, value in start_values:
            s.setReal([vr[var]], [value])
        s.exitInitializationMode()
        rows, t = [], 0.0
        for k in range(n1):
            for at, var, value in changes:
                if at == k:
                    s.setReal([vr[var]], [value])
            s.setReal([vr["heave_m"], vr["heave_vel_mps"]], [0.1 * math.sin(t), 0.1 * math.cos(t)])
            s.doStep(currentCommunicationPoint=t, communicationStepSize=h)
            t += h
            rows.append(s.getReal(outs))
        s.terminate()
        s.freeInstance()
        return np.array(rows)

    def close(a, b):
        scale = np.maximum(np.maximum(np.abs(a), np.abs(b)), 1e-6)
        return float(np.max(np.abs(a - b) / scale))

    base = trace("base")
    # A sensor term's offset: the plant untouched, the readings those of a run with the new
    # offset once the term's lag has forgotten the old one (1 s: 100 lags of 10 ms).
    off = float(vars[sensor].start)
    new = off + 40.0
    changed = trace("sensor", [(n0, sensor, new)])
    fresh = trace("sensor_fresh", start_values=[(sensor, new)])
    assert np.array_equal(changed[:n0], base[:n0]), "no effect before the change"
    assert np.array_equal(changed[:, truth], base[:, truth]), "a sensor term leaves the plant as it was"
    late = n0 + 100
    d = close(changed[late:], fresh[late:])
    print("%s %s -> %g at t = %g s: from t = %g s the outputs of a run with it, to %.2g relative" % (sensor, off, new, n0 * h, late * h, d))
    if not d <= REL:
        sys.exit("%s changed between steps: %.3g relative from a run with that value" % (sensor, d))
    if not close(changed[n0 + 1 :], base[n0 + 1 :]) > 1e-6:
        sys.exit("%s changed between steps had no effect" % sensor)
    # A force term's coefficient: the state goes on from where it was (no effect before, the
    # trajectory leaves the old one after).
    k0 = float(vars[force].start)
    heavy = trace("force", [(n0, force, 10 * k0)])
    assert np.array_equal(heavy[:n0], base[:n0]), "no effect before the change"
    stroke = names.index("gt001_stroke_m")
    jump = abs(heavy[n0, stroke] - base[n0, stroke])
    after = np.max(np.abs(heavy[n0:, stroke] - base[n0:, stroke]))
    print("%s x10 at t = %g s: stroke continuous (%.2g m in the first step), %.3g m apart after" % (force, n0 * h, jump, after))
    if not (after > 1e-5 and jump < after):
        sys.exit("%s changed between steps: stroke %.3g m apart, first step %.3g m" % (force, after, jump))
    # A bad value between steps: fmi2Error naming it, the old value kept, the instance goes on.
    s = slave(md, unzipdir, "bad", logged)
    s.setupExperiment(startTime=0.0)
    s.enterInitializationMode()
    s.exitInitializationMode()
    t = 0.0
    for k in range(n1):
        if k == n0:
            hi = vars[sensor].max
            bad = float(hi) * 2 + 1 if hi is not None else float("nan")
            expect_error("%s = %g between steps" % (sensor, bad), lambda: s.setReal([vr[sensor]], [bad]), logged, sensor)
            assert s.getReal([vr[sensor]]) == [off]
            expect_error("core.mass between steps", lambda: s.setReal([vr["core.mass"]], [300.0]), logged, "core.mass")
        s.setReal([vr["heave_m"], vr["heave_vel_mps"]], [0.1 * math.sin(t), 0.1 * math.cos(t)])
        s.doStep(currentCommunicationPoint=t, communicationStepSize=h)
        t += h
    assert s.getReal(outs) == list(base[-1]), "after a refused value the instance runs on as before"
    s.terminate()
    s.freeInstance()
    print("tunable: ok")


if __name__ == "__main__":
    cmd = sys.argv[1]
    if cmd == "exact":
        exact(*sys.argv[2:5])
    elif cmd == "passive":
        passive(sys.argv[2], sys.argv[3], sys.argv[4], float(sys.argv[5]))
    elif cmd == "api":
        api(sys.argv[2])
    elif cmd == "tunable":
        tunable(*sys.argv[2:5])
    else:
        sys.exit(__doc__)
