//! The FMI 2.0 co-simulation C ABI of crowntwin's reduced plant: `fmi2Instantiate` reads the
//! model file from the FMU's `resources/`, every other call is a thin translation onto
//! [`crowntwin::cosim::CoSim`], which holds the interface's rules (variables, units, bounds,
//! states, errors).
//!
//! Why no FMI crate: the maintained Rust family (`fmi`, `fmi-sys`, `fmi-schema`, `fmi-export`
//! of rust-fmi) exports FMUs only for FMI 3.0 (`fmi-export`); for FMI 2.0 it offers the
//! importer's side (`fmi`, loading an FMU through `libloading`) and bindgen bindings
//! (`fmi-sys`, which need libclang at build time to produce what here are a dozen C typedefs).
//! The 2.0 exporter is therefore written here against the standard's `fmi2Functions.h`,
//! `fmi2FunctionTypes.h` and `fmi2TypesPlatform.h` (FMI 2.0.4): `fmi2Real` = double,
//! `fmi2Integer`/`fmi2Boolean` = int, `fmi2ValueReference` = unsigned int, `fmi2Status` an int
//! enum, the callbacks a struct of five pointers.
//!
//! Never across the ABI: a panic (each entry point runs inside `catch_unwind`, a panic becomes
//! `fmi2Error` with its message to the logger), a null or foreign pointer taken for an instance
//! (checked against the instances this library made), or an abort. Every error goes to the
//! importer's logger callback with the instance's name, category `logStatusError`. After
//! `fmi2Error` the instance answers getters, `fmi2Reset` (back to the start values: usable
//! again) and `fmi2FreeInstance`. Instances share nothing: several live in one process.

#![allow(non_camel_case_types, non_snake_case, clippy::missing_safety_doc)]

use crowntwin::cosim::describe::guid;
use crowntwin::cosim::package::RESOURCE_MODEL;
use crowntwin::cosim::{CoSim, CoSimError};
use crowntwin::sim::model::Model;
use std::collections::HashSet;
use std::ffi::{CStr, CString, c_char, c_int, c_uint, c_void};
use std::panic::{AssertUnwindSafe, catch_unwind};
use std::sync::Mutex;

type fmi2Component = *mut c_void;
type fmi2ComponentEnvironment = *mut c_void;
type fmi2FMUstate = *mut c_void;
type fmi2ValueReference = c_uint;
type fmi2Real = f64;
type fmi2Integer = c_int;
type fmi2Boolean = c_int;
type fmi2String = *const c_char;
type fmi2Byte = c_char;

/// fmi2Status.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum fmi2Status {
    fmi2OK = 0,
    fmi2Warning = 1,
    fmi2Discard = 2,
    fmi2Error = 3,
    fmi2Fatal = 4,
    fmi2Pending = 5,
}
use fmi2Status::*;

/// fmi2Type: only co-simulation.
const FMI2_COSIMULATION: c_int = 1;

type fmi2CallbackLogger =
    Option<unsafe extern "C" fn(fmi2ComponentEnvironment, fmi2String, fmi2Status, fmi2String, fmi2String, ...)>;

/// fmi2CallbackFunctions.
#[repr(C)]
pub struct fmi2CallbackFunctions {
    logger: fmi2CallbackLogger,
    allocate_memory: Option<unsafe extern "C" fn(usize, usize) -> *mut c_void>,
    free_memory: Option<unsafe extern "C" fn(*mut c_void)>,
    step_finished: Option<unsafe extern "C" fn(fmi2ComponentEnvironment, fmi2Status)>,
    component_environment: fmi2ComponentEnvironment,
}

/// Where an instance is in FMI 2.0's co-simulation state machine (§4.2.4).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Phase {
    Instantiated,
    Initialization,
    Step,
    Terminated,
    /// A call failed (fmi2Error): getters, reset and free only.
    Error,
}

struct Instance {
    name: CString,
    logger: fmi2CallbackLogger,
    env: fmi2ComponentEnvironment,
    debug: bool,
    cosim: CoSim,
    phase: Phase,
    start_time: f64,
}

/// An FMU state (fmi2GetFMUstate): the interface and the phase.
struct Saved {
    cosim: CoSim,
    phase: Phase,
}

/// The instances this library made (addresses), so a pointer that is not one is refused
/// instead of followed.
static INSTANCES: Mutex<Option<HashSet<usize>>> = Mutex::new(None);
static STATES: Mutex<Option<HashSet<usize>>> = Mutex::new(None);

fn registry(set: &Mutex<Option<HashSet<usize>>>, f: impl FnOnce(&mut HashSet<usize>) -> bool) -> bool {
    let mut g = set.lock().unwrap_or_else(|p| p.into_inner());
    f(g.get_or_insert_with(HashSet::new))
}

fn c_text(s: &str) -> CString {
    CString::new(s.replace('\0', " ")).unwrap_or_default()
}

impl Instance {
    fn log(&self, status: fmi2Status, category: &str, message: &str) {
        log_to(self.logger, self.env, &self.name, status, category, message);
    }

    fn fail(&mut self, message: &str) -> fmi2Status {
        self.log(fmi2Error, "logStatusError", message);
        self.phase = Phase::Error;
        fmi2Error
    }

    /// A refusal that leaves the instance as it was (a value it does not take).
    fn refuse(&self, message: &str) -> fmi2Status {
        self.log(fmi2Error, "logStatusError", message);
        fmi2Error
    }
}

fn log_to(
    logger: fmi2CallbackLogger,
    env: fmi2ComponentEnvironment,
    name: &CStr,
    status: fmi2Status,
    category: &str,
    message: &str,
) {
    if let Some(f) = logger {
        let (cat, msg) = (c_text(category), c_text(message));
        // The message goes through "%s": a '%' in it is not a format directive.
        unsafe { f(env, name.as_ptr(), status, cat.as_ptr(), c"%s".as_ptr(), msg.as_ptr()) };
    }
}

fn panic_text(p: Box<dyn std::any::Any + Send>) -> String {
    p.downcast_ref::<&str>()
        .map(|s| s.to_string())
        .or_else(|| p.downcast_ref::<String>().cloned())
        .unwrap_or_else(|| "unknown panic".into())
}

/// Runs `f` on the instance `c` with panics caught: a null or unknown pointer is fmi2Error
/// (nothing to log to), a panic fmi2Error with its message and the instance in its error phase.
fn with(c: fmi2Component, what: &str, f: impl FnOnce(&mut Instance) -> fmi2Status) -> fmi2Status {
    if c.is_null() || !registry(&INSTANCES, |s| s.contains(&(c as usize))) {
        return fmi2Error;
    }
    // SAFETY: `c` is an instance this library made and has not freed (checked above).
    let inst = unsafe { &mut *(c as *mut Instance) };
    match catch_unwind(AssertUnwindSafe(|| f(&mut *inst))) {
        Ok(s) => s,
        Err(p) => {
            let m = format!("{what}: internal error: {}", panic_text(p));
            inst.fail(&m)
        }
    }
}

/// Status of a `CoSim` result: errors logged; a refused value keeps the phase.
fn status(inst: &mut Instance, what: &str, r: Result<(), CoSimError>) -> fmi2Status {
    match r {
        Ok(()) => fmi2OK,
        Err(e @ (CoSimError::Diverged(_) | CoSimError::Sensor(_) | CoSimError::Reading { .. })) => {
            inst.fail(&format!("{what}: {e}"))
        }
        Err(e) => inst.refuse(&format!("{what}: {e}")),
    }
}

unsafe fn slice<'a, T>(p: *const T, n: usize) -> Option<&'a [T]> {
    if n == 0 {
        Some(&[])
    } else if p.is_null() {
        None
    } else {
        // SAFETY: the importer passes n elements at p (FMI 2.0 §2.1.7).
        Some(unsafe { std::slice::from_raw_parts(p, n) })
    }
}

unsafe fn slice_mut<'a, T>(p: *mut T, n: usize) -> Option<&'a mut [T]> {
    if n == 0 {
        Some(&mut [])
    } else if p.is_null() {
        None
    } else {
        // SAFETY: as above, writable.
        Some(unsafe { std::slice::from_raw_parts_mut(p, n) })
    }
}

/// The folder a `fmuResourceLocation` URI names (`file:///p`, `file://localhost/p`, `file:/p`,
/// percent-encoded).
fn resource_dir(uri: &str) -> Result<std::path::PathBuf, String> {
    let rest = uri
        .strip_prefix("file://localhost/")
        .map(|r| format!("/{r}"))
        .or_else(|| uri.strip_prefix("file:///").map(|r| format!("/{r}")))
        .or_else(|| uri.strip_prefix("file:/").map(|r| format!("/{r}")))
        .ok_or_else(|| format!("fmuResourceLocation '{uri}' is not a file: URI"))?;
    let b = rest.as_bytes();
    let mut out = Vec::with_capacity(b.len());
    let mut i = 0;
    while i < b.len() {
        if b[i] == b'%' && i + 2 < b.len() {
            if let Ok(v) = u8::from_str_radix(&rest[i + 1..i + 3], 16) {
                out.push(v);
                i += 3;
                continue;
            }
        }
        out.push(b[i]);
        i += 1;
    }
    let s = String::from_utf8(out).map_err(|_| format!("fmuResourceLocation '{uri}' is not UTF-8"))?;
    Ok(std::path::PathBuf::from(s))
}

fn text(p: fmi2String) -> Option<String> {
    // SAFETY: FMI strings are NUL-terminated when not null.
    (!p.is_null()).then(|| unsafe { CStr::from_ptr(p) }.to_string_lossy().into_owned())
}

#[unsafe(no_mangle)]
pub extern "C" fn fmi2GetTypesPlatform() -> *const c_char {
    c"default".as_ptr()
}

#[unsafe(no_mangle)]
pub extern "C" fn fmi2GetVersion() -> *const c_char {
    c"2.0".as_ptr()
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2Instantiate(
    instance_name: fmi2String,
    fmu_type: c_int,
    fmu_guid: fmi2String,
    resource_location: fmi2String,
    functions: *const fmi2CallbackFunctions,
    _visible: fmi2Boolean,
    logging_on: fmi2Boolean,
) -> fmi2Component {
    let r = catch_unwind(AssertUnwindSafe(|| {
        let (logger, env) = if functions.is_null() {
            (None, std::ptr::null_mut())
        } else {
            // SAFETY: the importer's callback struct, valid for the instance's life.
            let f = unsafe { &*functions };
            (f.logger, f.component_environment)
        };
        let name = c_text(&text(instance_name).unwrap_or_else(|| "crowntwin".into()));
        let fail = |m: &str| {
            log_to(
                logger,
                env,
                &name,
                fmi2Error,
                "logStatusError",
                &format!("fmi2Instantiate: {m}"),
            );
            std::ptr::null_mut()
        };
        if fmu_type != FMI2_COSIMULATION {
            return fail("this FMU is for co-simulation only (fmi2CoSimulation)");
        }
        let Some(uri) = text(resource_location) else {
            return fail("no fmuResourceLocation: the model file is in the FMU's resources folder");
        };
        let dir = match resource_dir(&uri) {
            Ok(d) => d,
            Err(m) => return fail(&m),
        };
        let path = dir.join(RESOURCE_MODEL);
        // Bounded, a regular file only (crowntwin::data::input): the resources folder is the
        // importer's to unpack.
        let model_text = match crowntwin::data::input::read_text(&path) {
            Ok(t) => t,
            Err(e) => return fail(&e.to_string()),
        };
        let expected = guid(&model_text);
        if let Some(g) = text(fmu_guid).filter(|g| *g != expected) {
            return fail(&format!(
                "GUID {g} does not belong to this FMU's model file (its GUID is {expected})"
            ));
        }
        let model = match Model::parse(&model_text, &path.display().to_string()) {
            Ok(m) => m,
            Err(e) => return fail(&e.to_string()),
        };
        let inst = Box::new(Instance {
            name,
            logger,
            env,
            debug: logging_on != 0,
            cosim: CoSim::new(&model),
            phase: Phase::Instantiated,
            start_time: 0.0,
        });
        let p = Box::into_raw(inst) as fmi2Component;
        registry(&INSTANCES, |s| s.insert(p as usize));
        p
    }));
    r.unwrap_or(std::ptr::null_mut())
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2FreeInstance(c: fmi2Component) {
    let _ = catch_unwind(|| {
        if !c.is_null() && registry(&INSTANCES, |s| s.remove(&(c as usize))) {
            // SAFETY: made by fmi2Instantiate, removed from the registry just now: freed once.
            drop(unsafe { Box::from_raw(c as *mut Instance) });
        }
    });
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2SetDebugLogging(
    c: fmi2Component,
    logging_on: fmi2Boolean,
    _n: usize,
    _categories: *const fmi2String,
) -> fmi2Status {
    with(c, "fmi2SetDebugLogging", |i| {
        i.debug = logging_on != 0;
        fmi2OK
    })
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2SetupExperiment(
    c: fmi2Component,
    _tolerance_defined: fmi2Boolean,
    _tolerance: fmi2Real,
    start_time: fmi2Real,
    _stop_time_defined: fmi2Boolean,
    _stop_time: fmi2Real,
) -> fmi2Status {
    with(c, "fmi2SetupExperiment", |i| {
        if i.phase != Phase::Instantiated {
            return i.refuse("fmi2SetupExperiment: only after fmi2Instantiate or fmi2Reset");
        }
        if !start_time.is_finite() {
            return i.refuse(&format!("fmi2SetupExperiment: start time {start_time} is not finite"));
        }
        i.start_time = start_time;
        fmi2OK
    })
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2EnterInitializationMode(c: fmi2Component) -> fmi2Status {
    with(c, "fmi2EnterInitializationMode", |i| {
        if i.phase != Phase::Instantiated {
            return i.refuse("fmi2EnterInitializationMode: only after fmi2Instantiate or fmi2Reset");
        }
        i.phase = Phase::Initialization;
        fmi2OK
    })
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2ExitInitializationMode(c: fmi2Component) -> fmi2Status {
    with(c, "fmi2ExitInitializationMode", |i| {
        if i.phase != Phase::Initialization {
            return i.refuse("fmi2ExitInitializationMode: not in initialization mode");
        }
        let t0 = i.start_time;
        match i.cosim.initialize(t0) {
            Ok(()) => {
                i.phase = Phase::Step;
                if i.debug {
                    i.log(fmi2OK, "logAll", &format!("plant at rest at t = {t0} s"));
                }
                fmi2OK
            }
            Err(e) => i.fail(&format!("fmi2ExitInitializationMode: {e}")),
        }
    })
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2Terminate(c: fmi2Component) -> fmi2Status {
    with(c, "fmi2Terminate", |i| {
        if !matches!(i.phase, Phase::Step | Phase::Initialization) {
            return i.refuse("fmi2Terminate: not in step or initialization mode");
        }
        i.phase = Phase::Terminated;
        fmi2OK
    })
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2Reset(c: fmi2Component) -> fmi2Status {
    with(c, "fmi2Reset", |i| {
        i.cosim.reset();
        i.phase = Phase::Instantiated;
        i.start_time = 0.0;
        fmi2OK
    })
}

/// Setters are refused after fmi2Terminate and in the error phase (FMI 2.0 §4.2.4).
fn may_set(i: &Instance, what: &str) -> Result<(), fmi2Status> {
    match i.phase {
        Phase::Terminated | Phase::Error => Err(i.refuse(&format!(
            "{what}: the instance is {}; reset it first",
            if i.phase == Phase::Error {
                "in error"
            } else {
                "terminated"
            }
        ))),
        _ => Ok(()),
    }
}

macro_rules! getter {
    ($fname:ident, $t:ty, $get:ident, $conv:expr) => {
        #[unsafe(no_mangle)]
        pub unsafe extern "C" fn $fname(
            c: fmi2Component,
            vr: *const fmi2ValueReference,
            n: usize,
            value: *mut $t,
        ) -> fmi2Status {
            with(c, stringify!($fname), |i| {
                let (Some(vr), Some(out)) = (unsafe { slice(vr, n) }, unsafe { slice_mut(value, n) }) else {
                    return i.refuse(concat!(stringify!($fname), ": null array"));
                };
                for (r, o) in vr.iter().zip(out.iter_mut()) {
                    match i.cosim.$get(*r) {
                        Ok(v) => *o = $conv(v),
                        Err(e) => return i.refuse(&format!("{}: {e}", stringify!($fname))),
                    }
                }
                fmi2OK
            })
        }
    };
}

macro_rules! setter {
    ($fname:ident, $t:ty, $set:ident, $conv:expr) => {
        #[unsafe(no_mangle)]
        pub unsafe extern "C" fn $fname(
            c: fmi2Component,
            vr: *const fmi2ValueReference,
            n: usize,
            value: *const $t,
        ) -> fmi2Status {
            with(c, stringify!($fname), |i| {
                if let Err(s) = may_set(i, stringify!($fname)) {
                    return s;
                }
                let (Some(vr), Some(vals)) = (unsafe { slice(vr, n) }, unsafe { slice(value, n) }) else {
                    return i.refuse(concat!(stringify!($fname), ": null array"));
                };
                for (r, v) in vr.iter().zip(vals) {
                    let res = i.cosim.$set(*r, $conv(*v));
                    let s = status(i, stringify!($fname), res);
                    if s != fmi2OK {
                        return s;
                    }
                }
                fmi2OK
            })
        }
    };
}

getter!(fmi2GetReal, fmi2Real, get_real, |v: f64| v);
getter!(fmi2GetInteger, fmi2Integer, get_integer, |v: i32| v);
getter!(fmi2GetBoolean, fmi2Boolean, get_boolean, |v: bool| v as c_int);
setter!(fmi2SetReal, fmi2Real, set_real, |v: f64| v);
setter!(fmi2SetInteger, fmi2Integer, set_integer, |v: c_int| v);
setter!(fmi2SetBoolean, fmi2Boolean, set_boolean, |v: c_int| v != 0);

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2GetString(
    c: fmi2Component,
    _vr: *const fmi2ValueReference,
    n: usize,
    _value: *mut fmi2String,
) -> fmi2Status {
    with(c, "fmi2GetString", |i| {
        if n == 0 {
            fmi2OK
        } else {
            i.refuse("fmi2GetString: this FMU has no String variables")
        }
    })
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2SetString(
    c: fmi2Component,
    _vr: *const fmi2ValueReference,
    n: usize,
    _value: *const fmi2String,
) -> fmi2Status {
    with(c, "fmi2SetString", |i| {
        if n == 0 {
            fmi2OK
        } else {
            i.refuse("fmi2SetString: this FMU has no String variables")
        }
    })
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2DoStep(
    c: fmi2Component,
    t: fmi2Real,
    h: fmi2Real,
    _no_set_prior: fmi2Boolean,
) -> fmi2Status {
    with(c, "fmi2DoStep", |i| {
        if i.phase != Phase::Step {
            return i.refuse("fmi2DoStep: not in step mode (initialise first, or reset after an error)");
        }
        let r = i.cosim.do_step(t, h);
        let s = status(i, "fmi2DoStep", r);
        if s == fmi2OK && i.debug {
            i.log(fmi2OK, "logAll", &format!("stepped to t = {} s", t + h));
        }
        s
    })
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2CancelStep(c: fmi2Component) -> fmi2Status {
    with(c, "fmi2CancelStep", |i| {
        i.refuse("fmi2CancelStep: steps are synchronous (canRunAsynchronuously = false)")
    })
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2GetFMUstate(c: fmi2Component, state: *mut fmi2FMUstate) -> fmi2Status {
    with(c, "fmi2GetFMUstate", |i| {
        if state.is_null() {
            return i.refuse("fmi2GetFMUstate: null state pointer");
        }
        let saved = Saved {
            cosim: i.cosim.clone(),
            phase: i.phase,
        };
        // SAFETY: `state` is a valid pointer to a state slot (checked non-null).
        let slot = unsafe { &mut *state };
        if !slot.is_null() && registry(&STATES, |s| s.contains(&(*slot as usize))) {
            // SAFETY: a state of this library, overwritten in place (FMI 2.0 §2.1.8).
            unsafe { *(*slot as *mut Saved) = saved };
        } else {
            let p = Box::into_raw(Box::new(saved)) as fmi2FMUstate;
            registry(&STATES, |s| s.insert(p as usize));
            *slot = p;
        }
        fmi2OK
    })
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2SetFMUstate(c: fmi2Component, state: fmi2FMUstate) -> fmi2Status {
    with(c, "fmi2SetFMUstate", |i| {
        if state.is_null() || !registry(&STATES, |s| s.contains(&(state as usize))) {
            return i.refuse("fmi2SetFMUstate: not a state of this FMU");
        }
        // SAFETY: a live state of this library (checked against the registry).
        let s = unsafe { &*(state as *const Saved) };
        if s.cosim.model().name != i.cosim.model().name {
            return i.refuse("fmi2SetFMUstate: the state belongs to another model");
        }
        i.cosim = s.cosim.clone();
        i.phase = s.phase;
        fmi2OK
    })
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2FreeFMUstate(c: fmi2Component, state: *mut fmi2FMUstate) -> fmi2Status {
    with(c, "fmi2FreeFMUstate", |i| {
        if state.is_null() {
            return i.refuse("fmi2FreeFMUstate: null state pointer");
        }
        // SAFETY: a valid slot (checked non-null).
        let slot = unsafe { &mut *state };
        if slot.is_null() {
            return fmi2OK;
        }
        if registry(&STATES, |s| s.remove(&(*slot as usize))) {
            // SAFETY: made by fmi2GetFMUstate, removed from the registry: freed once.
            drop(unsafe { Box::from_raw(*slot as *mut Saved) });
            *slot = std::ptr::null_mut();
            fmi2OK
        } else {
            i.refuse("fmi2FreeFMUstate: not a state of this FMU")
        }
    })
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2SerializedFMUstateSize(
    c: fmi2Component,
    _s: fmi2FMUstate,
    _size: *mut usize,
) -> fmi2Status {
    with(c, "fmi2SerializedFMUstateSize", |i| {
        i.refuse("fmi2SerializedFMUstateSize: canSerializeFMUstate = false")
    })
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2SerializeFMUstate(
    c: fmi2Component,
    _s: fmi2FMUstate,
    _b: *mut fmi2Byte,
    _n: usize,
) -> fmi2Status {
    with(c, "fmi2SerializeFMUstate", |i| {
        i.refuse("fmi2SerializeFMUstate: canSerializeFMUstate = false")
    })
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2DeSerializeFMUstate(
    c: fmi2Component,
    _b: *const fmi2Byte,
    _n: usize,
    _s: *mut fmi2FMUstate,
) -> fmi2Status {
    with(c, "fmi2DeSerializeFMUstate", |i| {
        i.refuse("fmi2DeSerializeFMUstate: canSerializeFMUstate = false")
    })
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2GetDirectionalDerivative(
    c: fmi2Component,
    _u: *const fmi2ValueReference,
    _nu: usize,
    _z: *const fmi2ValueReference,
    _nz: usize,
    _dv: *const fmi2Real,
    _dz: *mut fmi2Real,
) -> fmi2Status {
    with(c, "fmi2GetDirectionalDerivative", |i| {
        i.refuse("fmi2GetDirectionalDerivative: providesDirectionalDerivative = false")
    })
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2SetRealInputDerivatives(
    c: fmi2Component,
    _vr: *const fmi2ValueReference,
    _n: usize,
    _order: *const fmi2Integer,
    _v: *const fmi2Real,
) -> fmi2Status {
    with(c, "fmi2SetRealInputDerivatives", |i| {
        i.refuse(
            "fmi2SetRealInputDerivatives: canInterpolateInputs = false (give heave_vel_mps and heave_acc_mps2 instead)",
        )
    })
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2GetRealOutputDerivatives(
    c: fmi2Component,
    _vr: *const fmi2ValueReference,
    _n: usize,
    _order: *const fmi2Integer,
    _v: *mut fmi2Real,
) -> fmi2Status {
    with(c, "fmi2GetRealOutputDerivatives", |i| {
        i.refuse("fmi2GetRealOutputDerivatives: maxOutputDerivativeOrder = 0")
    })
}

/// fmi2StatusKind is not answered: steps are synchronous.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2GetStatus(c: fmi2Component, _k: c_int, _v: *mut fmi2Status) -> fmi2Status {
    with(c, "fmi2GetStatus", |_| fmi2Discard)
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2GetRealStatus(c: fmi2Component, _k: c_int, _v: *mut fmi2Real) -> fmi2Status {
    with(c, "fmi2GetRealStatus", |_| fmi2Discard)
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2GetIntegerStatus(c: fmi2Component, _k: c_int, _v: *mut fmi2Integer) -> fmi2Status {
    with(c, "fmi2GetIntegerStatus", |_| fmi2Discard)
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2GetBooleanStatus(c: fmi2Component, _k: c_int, _v: *mut fmi2Boolean) -> fmi2Status {
    with(c, "fmi2GetBooleanStatus", |_| fmi2Discard)
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2GetStringStatus(c: fmi2Component, _k: c_int, _v: *mut fmi2String) -> fmi2Status {
    with(c, "fmi2GetStringStatus", |_| fmi2Discard)
}

#[cfg(test)]
mod tests {
    use super::resource_dir;

    #[test]
    fn resource_uris() {
        assert_eq!(
            resource_dir("file:///tmp/a%20b/resources").unwrap().to_str(),
            Some("/tmp/a b/resources")
        );
        assert_eq!(resource_dir("file:/tmp/x").unwrap().to_str(), Some("/tmp/x"));
        assert_eq!(resource_dir("file://localhost/tmp/x").unwrap().to_str(), Some("/tmp/x"));
        assert!(resource_dir("http://x/y").is_err());
    }
}
