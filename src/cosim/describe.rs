//! `modelDescription.xml` (FMI 2.0, co-simulation) of a model's [`CoSim`](super::CoSim)
//! interface, and the GUID that ties the description to the model file the FMU carries.

use super::{Causality, CoSim, VarType, Variable};
use crate::sim::model::Model;
use std::fmt::Write as _;

/// The FMU's model identifier: the name of its shared library (`binaries/linux64/<id>.so`).
pub const MODEL_IDENTIFIER: &str = "crowntwin_fmu";

/// The GUID of an FMU carrying model file text `model_text`: a 128-bit FNV-1a hash of the
/// crate's version and the text, so a description and a resource file that do not belong
/// together are told apart at instantiation.
pub fn guid(model_text: &str) -> String {
    let mut h: u128 = 0x6c62272e07bb014262b821756295c58d;
    let prime: u128 = 0x0000000001000000000000000000013B;
    for b in env!("CARGO_PKG_VERSION").bytes().chain([0u8]).chain(model_text.bytes()) {
        h ^= u128::from(b);
        h = h.wrapping_mul(prime);
    }
    let x = format!("{h:032x}");
    format!(
        "{{{}-{}-{}-{}-{}}}",
        &x[0..8],
        &x[8..12],
        &x[12..16],
        &x[16..20],
        &x[20..32]
    )
}

/// XML text escaping for attribute values.
pub fn escape(s: &str) -> String {
    let mut o = String::with_capacity(s.len());
    for c in s.chars() {
        match c {
            '&' => o.push_str("&amp;"),
            '<' => o.push_str("&lt;"),
            '>' => o.push_str("&gt;"),
            '"' => o.push_str("&quot;"),
            '\'' => o.push_str("&apos;"),
            c if (c as u32) < 0x20 => o.push(' '),
            c => o.push(c),
        }
    }
    o
}

/// SI base-unit exponents (kg, m, s, K, rad) and factor of the units the interface uses; None:
/// a unit given by a custom effect that this table does not know (declared without them).
fn base_unit(u: &str) -> Option<(&'static str, f64)> {
    Some(match u {
        "m" => ("m=\"1\"", 1.0),
        "m/s" => ("m=\"1\" s=\"-1\"", 1.0),
        "m/s2" => ("m=\"1\" s=\"-2\"", 1.0),
        "N" => ("kg=\"1\" m=\"1\" s=\"-2\"", 1.0),
        "N.m" => ("kg=\"1\" m=\"2\" s=\"-2\"", 1.0),
        "Pa" => ("kg=\"1\" m=\"-1\" s=\"-2\"", 1.0),
        "bar" => ("kg=\"1\" m=\"-1\" s=\"-2\"", 1e5),
        "s" => ("s=\"1\"", 1.0),
        "kg" => ("kg=\"1\"", 1.0),
        "K" => ("K=\"1\"", 1.0),
        "rad" => ("rad=\"1\"", 1.0),
        "rpm" => ("rad=\"1\" s=\"-1\"", std::f64::consts::TAU / 60.0),
        "m3" => ("m=\"3\"", 1.0),
        "m2" => ("m=\"2\"", 1.0),
        "m3/s" => ("m=\"3\" s=\"-1\"", 1.0),
        "N/m" => ("kg=\"1\" s=\"-2\"", 1.0),
        "N.s/m" => ("kg=\"1\" s=\"-1\"", 1.0),
        "N/s" => ("kg=\"1\" m=\"1\" s=\"-3\"", 1.0),
        "N/Pa" => ("m=\"2\"", 1.0),
        _ => return None,
    })
}

/// Shortest text that reads back as the same f64.
fn num(x: f64) -> String {
    format!("{x:e}")
}

/// `modelDescription.xml` of `model`'s interface; `model_text`: the model file as the FMU
/// carries it (for the GUID).
pub fn model_description(model: &Model, model_text: &str) -> String {
    let vars = CoSim::variables(model);
    let mut units: Vec<&str> = vars
        .iter()
        .map(|v| v.unit.as_str())
        .filter(|u| !u.is_empty() && *u != "1")
        .collect();
    units.sort_unstable();
    units.dedup();
    let mut x = String::new();
    let _ = writeln!(x, "<?xml version=\"1.0\" encoding=\"UTF-8\"?>");
    let description = if model.description.is_empty() {
        format!(
            "crowntwin reduced plant of the crown-mounted compensator, model {}",
            model.name
        )
    } else {
        format!("crowntwin reduced plant, model {}: {}", model.name, model.description)
    };
    let _ = writeln!(
        x,
        "<fmiModelDescription fmiVersion=\"2.0\" modelName=\"{}\" guid=\"{}\" description=\"{}\" generationTool=\"crowntwin {}\" variableNamingConvention=\"flat\" numberOfEventIndicators=\"0\">",
        escape(&format!("crowntwin_{}", model.name)),
        guid(model_text),
        escape(&description),
        env!("CARGO_PKG_VERSION"),
    );
    let _ = writeln!(
        x,
        "  <CoSimulation modelIdentifier=\"{MODEL_IDENTIFIER}\" needsExecutionTool=\"false\" canHandleVariableCommunicationStepSize=\"true\" canInterpolateInputs=\"false\" maxOutputDerivativeOrder=\"0\" canRunAsynchronuously=\"false\" canBeInstantiatedOnlyOncePerProcess=\"false\" canNotUseMemoryManagementFunctions=\"true\" canGetAndSetFMUstate=\"true\" canSerializeFMUstate=\"false\" providesDirectionalDerivative=\"false\"/>"
    );
    let _ = writeln!(x, "  <UnitDefinitions>");
    for u in &units {
        match base_unit(u) {
            Some((exps, factor)) if factor != 1.0 => {
                let _ = writeln!(
                    x,
                    "    <Unit name=\"{}\"><BaseUnit {exps} factor=\"{}\"/></Unit>",
                    escape(u),
                    num(factor)
                );
            }
            Some((exps, _)) => {
                let _ = writeln!(x, "    <Unit name=\"{}\"><BaseUnit {exps}/></Unit>", escape(u));
            }
            None => {
                let _ = writeln!(x, "    <Unit name=\"{}\"/>", escape(u));
            }
        }
    }
    let _ = writeln!(x, "  </UnitDefinitions>");
    let _ = writeln!(
        x,
        "  <DefaultExperiment startTime=\"0.0\" stopTime=\"60.0\" stepSize=\"{}\"/>",
        num(super::Config::default().internal_step_s)
    );
    let _ = writeln!(x, "  <ModelVariables>");
    for v in &vars {
        let _ = writeln!(x, "{}", scalar_variable(v));
    }
    let _ = writeln!(x, "  </ModelVariables>");
    let _ = writeln!(x, "  <ModelStructure>");
    let outputs: Vec<usize> = vars
        .iter()
        .enumerate()
        .filter(|(_, v)| v.causality == Causality::Output)
        .map(|(i, _)| i + 1)
        .collect();
    let _ = writeln!(x, "    <Outputs>");
    for i in &outputs {
        let _ = writeln!(x, "      <Unknown index=\"{i}\"/>");
    }
    let _ = writeln!(x, "    </Outputs>");
    let _ = writeln!(x, "    <InitialUnknowns>");
    for i in &outputs {
        let _ = writeln!(x, "      <Unknown index=\"{i}\"/>");
    }
    let _ = writeln!(x, "    </InitialUnknowns>");
    let _ = writeln!(x, "  </ModelStructure>");
    let _ = writeln!(x, "</fmiModelDescription>");
    x
}

fn scalar_variable(v: &Variable) -> String {
    let (causality, variability) = match v.causality {
        Causality::Input => ("input", "continuous"),
        Causality::Output => ("output", "continuous"),
        Causality::Parameter => ("parameter", "fixed"),
        Causality::TunableParameter => ("parameter", "tunable"),
    };
    let mut attrs = String::new();
    let has_start = v.causality != Causality::Output;
    match v.ty {
        VarType::Real => {
            if !v.unit.is_empty() && v.unit != "1" {
                let _ = write!(attrs, " unit=\"{}\"", escape(&v.unit));
            }
            if v.min.is_finite() {
                let _ = write!(attrs, " min=\"{}\"", num(v.min));
            }
            if v.max.is_finite() {
                let _ = write!(attrs, " max=\"{}\"", num(v.max));
            }
            if has_start {
                let _ = write!(attrs, " start=\"{}\"", num(v.start));
            }
        }
        VarType::Integer => {
            if v.min.is_finite() {
                let _ = write!(attrs, " min=\"{}\"", v.min as i64);
            }
            if v.max.is_finite() {
                let _ = write!(attrs, " max=\"{}\"", v.max as i64);
            }
            if has_start {
                let _ = write!(attrs, " start=\"{}\"", v.start as i64);
            }
        }
        VarType::Boolean => {
            if has_start {
                let _ = write!(attrs, " start=\"{}\"", v.start != 0.0);
            }
        }
    }
    let ty = match v.ty {
        VarType::Real => "Real",
        VarType::Integer => "Integer",
        VarType::Boolean => "Boolean",
    };
    format!(
        "    <ScalarVariable name=\"{}\" valueReference=\"{}\" description=\"{}\" causality=\"{causality}\" variability=\"{variability}\"><{ty}{attrs}/></ScalarVariable>",
        escape(&v.name),
        v.vr,
        escape(&v.description),
    )
}
