//! The diagnosis in words and figures: one text of every round, candidate, piece of evidence
//! and verdict, for `crowntwin diagnose`, the HMI's evidence view and its history alike.
//!
//! Everything here reads a [`Diagnosis`] (the `--json` object) and adds no number of its own:
//! the round outcomes say which candidate was added and why (the block t-statistic against
//! [`T_CRIT`], the held-out gain against [`MIN_RELATIVE_GAIN`], `diagnose`'s rules), the
//! evidence says which residual signature (docs/rig.md §6) the added effect removed, and
//! [`Regime`] names the samples a signature is measured on, so a view can show them.

use crate::identify::diagnose::{
    Candidate, ChannelRms, Diagnosis, Evidence, MIN_RELATIVE_GAIN, Round, SignatureMetric, T_CRIT,
};
use crate::identify::discover::{Proposal, Unexplained};
use crate::identify::fit::FitResult;
use crate::identify::replay::{OUT_CHANNELS, out_name};
use crate::identify::structure::Map;
use crate::sim::effects::EffectId;
use std::fmt;

/// Stroke rate below which a sample is "near a reversal", m/s (the signature's 2 cm/s,
/// `diagnose::signature_values`).
pub const NEAR_REVERSAL_MPS: f64 = 0.02;

/// The unit of an output channel by its name ("" for an unknown name).
pub fn unit_of(channel: &str) -> &'static str {
    (0..OUT_CHANNELS.len())
        .find(|&k| out_name(k) == channel)
        .map_or("", crate::identify::metrics::out_unit)
}

/// A number with as many significant digits as a reader needs (4), plain or scientific.
pub fn num(x: f64) -> String {
    if !x.is_finite() {
        return "–".into();
    }
    let a = x.abs();
    if a != 0.0 && !(1e-3..1e5).contains(&a) {
        return format!("{x:.3e}");
    }
    let digits = if a == 0.0 {
        0
    } else {
        (3 - a.log10().floor() as i32).clamp(0, 6) as usize
    };
    format!("{x:.digits$}")
}

/// Held-out RMS per channel with units: "WT002 15.04 N, PT001 0.002900 bar".
pub struct RmsText<'a>(pub &'a ChannelRms);

impl fmt::Display for RmsText<'_> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let parts: Vec<String> = self
            .0
            .iter()
            .map(|(k, v)| format!("{k} {} {}", num(*v), unit_of(k)).trim_end().to_string())
            .collect();
        f.write_str(&parts.join(", "))
    }
}

/// Effect ids joined by ", ".
pub fn names(v: &[EffectId]) -> String {
    v.iter().map(|e| e.as_str()).collect::<Vec<_>>().join(", ")
}

/// `n thing` / `n things`.
pub fn plural(n: usize, one: &str, many: &str) -> String {
    format!("{n} {}", if n == 1 { one } else { many })
}

/// The samples a piece of evidence speaks of.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Regime {
    /// The whole held-out part.
    HeldOut,
    /// Stroke rate magnitude below this, m/s (the velocity reversals).
    NearReversal(f64),
    /// Stroke rate magnitude above this, m/s (sliding).
    Moving(f64),
    /// A stroke × stroke-rate cell of the residual map: stroke in [a, b) m, rate in [c, d) m/s.
    Cell {
        /// Stroke range, m.
        stroke: (f64, f64),
        /// Stroke-rate range, m/s.
        rate: (f64, f64),
    },
}

impl Regime {
    /// Whether a sample at `stroke` (m) and `rate` (m/s) is in the regime.
    pub fn contains(&self, stroke: f64, rate: f64) -> bool {
        match *self {
            Regime::HeldOut => true,
            Regime::NearReversal(v) => rate.abs() < v,
            Regime::Moving(v) => rate.abs() > v,
            Regime::Cell {
                stroke: (a, b),
                rate: (c, d),
            } => stroke >= a && stroke < b && rate >= c && rate < d,
        }
    }

    /// The regime of a signature metric of `diagnose::signature_values`, by what it measures.
    pub fn of_metric(name: &str) -> Regime {
        if name.contains("near reversal") {
            Regime::NearReversal(NEAR_REVERSAL_MPS)
        } else if name.contains("friction-level") {
            Regime::Moving(NEAR_REVERSAL_MPS)
        } else {
            Regime::HeldOut
        }
    }

    /// The map cell with the largest mean residual magnitude.
    pub fn of_map(m: &Map) -> Option<Regime> {
        let mut best: Option<(f64, usize, usize)> = None;
        for (i, row) in m.mean.iter().enumerate() {
            for (j, &v) in row.iter().enumerate() {
                if v.is_finite() && best.is_none_or(|b| v.abs() > b.0) {
                    best = Some((v.abs(), i, j));
                }
            }
        }
        let (_, i, j) = best?;
        Some(Regime::Cell {
            stroke: (*m.stroke_edges.get(i)?, *m.stroke_edges.get(i + 1)?),
            rate: (*m.rate_edges.get(j)?, *m.rate_edges.get(j + 1)?),
        })
    }
}

impl fmt::Display for Regime {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            Regime::HeldOut => f.write_str("the held-out part"),
            Regime::NearReversal(v) => write!(f, "the velocity reversals (|stroke rate| < {:.0} cm/s)", 100.0 * v),
            Regime::Moving(v) => write!(f, "the sliding motion (|stroke rate| > {:.0} cm/s)", 100.0 * v),
            Regime::Cell {
                stroke: (a, b),
                rate: (c, d),
            } => write!(
                f,
                "stroke {:.0}–{:.0} mm at stroke rate {:+.0} to {:+.0} mm/s",
                1e3 * a,
                1e3 * b,
                1e3 * c,
                1e3 * d
            ),
        }
    }
}

/// What one round of the search decided.
#[derive(Debug, Clone, Copy)]
pub enum Outcome<'a> {
    /// The best candidate was real and was added.
    Added(&'a Candidate),
    /// The best candidate was not real: the search ended.
    Ended(&'a Candidate),
    /// No candidate was left to try.
    Empty,
}

/// One history row of a diagnosis: what changed and the held-out error after it.
#[derive(Debug, Clone, PartialEq)]
pub struct Step {
    /// What changed, in words.
    pub label: String,
    /// Effects of the model after the step.
    pub effects: Vec<EffectId>,
    /// Held-out RMS per channel after the step.
    pub heldout_rms: ChannelRms,
    /// Normalised held-out cost after the step.
    pub heldout_cost: f64,
}

/// What the verdict says when the held-out blocks could not have seen a missing effect of any
/// size ([`crate::identify::evidence::Power`]).
pub const NOT_ENOUGH_DATA: &str = "not enough data to tell";

impl Diagnosis {
    /// Whether the logs could tell: the block test had the power to see a missing effect
    /// (`verdict.power.sufficient`); when not, "nothing missing" means nothing.
    pub fn can_tell(&self) -> bool {
        self.verdict.power.sufficient
    }

    /// Whether the logs are too thin to say if structure remains beyond the vocabulary: the
    /// residual looks unstructured but the test could not have seen a missing effect.
    pub fn unexplained_untold(&self) -> bool {
        !self.can_tell() && self.verdict.unexplained.as_ref().is_some_and(|u| !u.structured)
    }

    /// What round `i` (0-based) decided.
    pub fn outcome(&self, i: usize) -> Outcome<'_> {
        let Some(r) = self.rounds.get(i) else {
            return Outcome::Empty;
        };
        match r.candidates.first() {
            Some(c) if self.verdict.missing.get(i) == Some(&c.effect) => Outcome::Added(c),
            Some(c) => Outcome::Ended(c),
            None => Outcome::Empty,
        }
    }

    /// Held-out RMS and cost of the model after round `i` (the next round's start, or the
    /// verdict's final model after the last).
    pub fn after_round(&self, i: usize) -> (&ChannelRms, f64) {
        match self.rounds.get(i + 1) {
            Some(r) => (&r.heldout_rms, r.heldout_cost),
            None => (&self.verdict.final_heldout_rms, self.verdict.final_heldout_cost),
        }
    }

    /// The evidence for the effect round `i` added.
    pub fn evidence_of(&self, i: usize) -> Option<&Evidence> {
        match self.outcome(i) {
            Outcome::Added(c) => self.evidence.iter().find(|e| e.effect == c.effect),
            _ => None,
        }
    }

    /// The history rows: the fitted start, then every round that added an effect, each naming
    /// what it added, what that replaced and why.
    pub fn steps(&self) -> Vec<Step> {
        let mut v = vec![Step {
            label: format!("diagnose: fitted start [{}]", names(&self.start_effects)),
            effects: self.start_effects.clone(),
            heldout_rms: self.baseline.heldout_rms.clone(),
            heldout_cost: self.baseline.heldout_cost,
        }];
        for i in 0..self.rounds.len() {
            if let Outcome::Added(c) = self.outcome(i) {
                let (rms, cost) = self.after_round(i);
                let effects = self
                    .rounds
                    .get(i + 1)
                    .map_or(self.verdict.final_effects.clone(), |r| r.effects.clone());
                v.push(Step {
                    label: format!("diagnose round {}: {}", i + 1, added_words(c)),
                    effects,
                    heldout_rms: rms.clone(),
                    heldout_cost: cost,
                });
            }
        }
        v
    }
}

/// "+ lugre (replacing coulomb_friction), gain 62 %, t 8.4".
fn added_words(c: &Candidate) -> String {
    let mut s = format!("+ {}", c.effect);
    if !c.replaces.is_empty() {
        s.push_str(&format!(" (replacing {})", names(&c.replaces)));
    }
    s.push_str(&format!(", gain {:.0} %, t {:.1}", 100.0 * c.gain, c.t_stat));
    s
}

/// Why a candidate is, or is not, real, in words (`diagnose`'s two criteria).
pub fn why(c: &Candidate) -> String {
    let t_ok = c.t_stat >= T_CRIT;
    let g_ok = c.gain >= MIN_RELATIVE_GAIN || c.channel_gain >= MIN_RELATIVE_GAIN;
    let t = format!("block t {:.1} {} {:.0}", c.t_stat, if t_ok { "≥" } else { "<" }, T_CRIT);
    let g = format!(
        "held-out gain {:.1} % (per channel {:.1} %) {} {:.0} %",
        100.0 * c.gain,
        100.0 * c.channel_gain,
        if g_ok { "≥" } else { "<" },
        100.0 * MIN_RELATIVE_GAIN
    );
    match (t_ok, g_ok) {
        (true, true) => format!("real: {t} and {g}"),
        (false, true) => format!("not real: {t} (the gain, {g}, could be chance)"),
        (true, false) => format!("not real: {g} (too small to be an effect, though {t})"),
        (false, false) => format!("not real: {t}, {g}"),
    }
}

impl fmt::Display for Outcome<'_> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Outcome::Added(c) => write!(f, "added {}: {}", added_words(c).trim_start_matches("+ "), why(c)),
            Outcome::Ended(c) => write!(f, "nothing added; the best candidate, {}, is {}", c.effect, why(c)),
            Outcome::Empty => f.write_str("nothing left to try"),
        }
    }
}

/// One candidate as a table row.
impl fmt::Display for Candidate {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "{:<22} cost {:>8.3}  gain {:>6.1} %  per channel {:>6.1} %  t {:>6.1}  {}  {}",
            self.effect.as_str(),
            self.heldout_cost,
            100.0 * self.gain,
            100.0 * self.channel_gain,
            self.t_stat,
            if self.significant { "real" } else { "-" },
            RmsText(&self.heldout_rms)
        )
    }
}

/// A signature metric: "name  before -> after (x % removed)".
impl fmt::Display for SignatureMetric {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "{}: {} → {} ({:.0} % removed)",
            self.name,
            num(self.before),
            num(self.after),
            100.0 * self.removed
        )
    }
}

impl Evidence {
    /// The evidence in one sentence: the signature and the two metrics it removed most.
    pub fn headline(&self) -> String {
        let top: Vec<String> = self
            .metrics
            .iter()
            .filter(|m| m.removed > 0.0)
            .take(2)
            .map(|m| {
                format!(
                    "{} {} → {} ({:.0} % removed)",
                    m.name,
                    num(m.before),
                    num(m.after),
                    100.0 * m.removed
                )
            })
            .collect();
        if top.is_empty() {
            format!("{} ({}): no signature fell", self.effect, self.signature)
        } else {
            format!("{} ({}): {}", self.effect, self.signature, top.join("; "))
        }
    }

    /// Where the evidence is: the regime of the metric it removed most.
    pub fn regime(&self) -> Regime {
        self.metrics
            .first()
            .map_or(Regime::HeldOut, |m| Regime::of_metric(&m.name))
    }
}

/// The evidence and its three largest metrics.
impl fmt::Display for Evidence {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(f, "evidence for {} ({}):", self.effect, self.signature)?;
        for m in self.metrics.iter().take(3) {
            writeln!(f, "  {m}")?;
        }
        Ok(())
    }
}

impl Proposal {
    /// "name = value ± error" for every parameter.
    pub fn params_text(&self) -> String {
        self.params
            .iter()
            .map(|(k, v)| {
                format!(
                    "{k} = {} ± {}",
                    num(*v),
                    num(self.std_err.get(k).copied().unwrap_or(f64::NAN))
                )
            })
            .collect::<Vec<_>>()
            .join(", ")
    }
}

/// One proposed term in words.
impl fmt::Display for Proposal {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "{} term {}: {}  [{}]  (gain {:.0} %, t {:.1})",
            self.kind,
            self.name,
            self.expression,
            self.params_text(),
            100.0 * self.gain,
            self.t_stat
        )
    }
}

impl Unexplained {
    /// The verdict in one line.
    pub fn verdict(&self) -> String {
        if !self.structured {
            "nothing structured remains beyond the sensors' noise".into()
        } else if !self.significant {
            "structured, but no term outside the vocabulary removes it on held-out data".into()
        } else {
            let t: Vec<&str> = self.terms.iter().map(|p| p.name.as_str()).collect();
            format!(
                "significant: something outside the vocabulary is missing; proposed {}",
                t.join(", ")
            )
        }
    }

    /// Where the structure is: the largest cell of the residual map, before.
    pub fn regime(&self) -> Option<Regime> {
        self.map.as_ref().and_then(|(_, m)| Regime::of_map(m))
    }
}

/// The unexplained part of a verdict: the residual's structure, the terms tried, the proposal.
impl fmt::Display for Unexplained {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if !self.structured {
            return writeln!(f, "unexplained: {}", self.verdict());
        }
        writeln!(f, "residual structure: {}", self.signature)?;
        for t in &self.tried {
            writeln!(
                f,
                "  term {} {:<26} screened {:>8.3}  gain {:>7}  t {:>6}  {}",
                t.step,
                t.name,
                t.screened_gain,
                t.gain.map_or("-".into(), |g| format!("{:.1} %", 100.0 * g)),
                t.t_stat.map_or("-".into(), |t| format!("{t:.1}")),
                if t.significant { "real" } else { "" }
            )?;
        }
        if !self.significant {
            return writeln!(f, "unexplained: {}", self.verdict());
        }
        for p in &self.terms {
            writeln!(f, "unexplained: significant; proposed {p}")?;
        }
        if let Some(p) = &self.proposal {
            writeln!(f, "with the proposal, held-out RMS: {}", RmsText(&p.heldout_rms))?;
        }
        Ok(())
    }
}

/// One round: the model, its cost, every candidate, the outcome.
pub struct RoundText<'a>(pub usize, pub &'a Round, pub Outcome<'a>);

impl fmt::Display for RoundText<'_> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let RoundText(i, r, o) = self;
        writeln!(
            f,
            "round {}: model [{}], held-out cost {:.3}",
            i + 1,
            names(&r.effects),
            r.heldout_cost
        )?;
        for c in &r.candidates {
            writeln!(f, "  {c}")?;
        }
        writeln!(f, "  → {o}")
    }
}

/// A unit as an engineer writes it, for the screen and the terminal: products with a centre
/// dot, squares and cubes as superscripts, negative powers as a denominator ("kg*m*s^-1" ->
/// "kg·m/s", "N*s/m" -> "N·s/m", "m^3/s" -> "m³/s"). Only the text changes: model files keep the
/// unit as typed (the parser reads `*` and `^`).
pub fn unit_text(unit: &str) -> String {
    fn power(base: &str, p: &str) -> String {
        match p {
            "1" => base.to_string(),
            "2" => format!("{base}²"),
            "3" => format!("{base}³"),
            _ => format!("{base}^{p}"),
        }
    }
    let u = unit.trim();
    // A plain product of factors (no quotient, no parentheses): negative powers go below.
    if !u.contains('/') && !u.contains('(') && u.contains("^-") {
        let (mut num, mut den) = (Vec::new(), Vec::new());
        for f in u.split('*') {
            match f.split_once('^') {
                Some((b, p)) if p.starts_with('-') => den.push(power(b, &p[1..])),
                Some((b, p)) => num.push(power(b, p)),
                None => num.push(f.to_string()),
            }
        }
        let top = if num.is_empty() {
            "1".to_string()
        } else {
            num.join("·")
        };
        return match den.len() {
            0 => top,
            1 => format!("{top}/{}", den[0]),
            _ => format!("{top}/({})", den.join("·")),
        };
    }
    u.replace('*', "·").replace("^2", "²").replace("^3", "³")
}

/// Estimates with standard errors, and a warning for every one that ended on its bound.
pub struct EstimatesText<'a>(pub &'a FitResult);

impl fmt::Display for EstimatesText<'_> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        for e in &self.0.estimates {
            writeln!(
                f,
                "{:<32} {:>12.5e} ± {:<10.2e} {}{}",
                e.name,
                e.value,
                e.std_err,
                unit_text(&e.unit),
                if e.at_bound { "  (on its bound)" } else { "" }
            )?;
        }
        for w in &self.0.warnings {
            writeln!(f, "warning: {w}")?;
        }
        Ok(())
    }
}

/// The whole diagnosis as `crowntwin diagnose` prints it.
impl fmt::Display for Diagnosis {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(f, "start: {}", names(&self.start_effects))?;
        writeln!(f, "baseline held-out RMS: {}", RmsText(&self.baseline.heldout_rms))?;
        for (i, r) in self.rounds.iter().enumerate() {
            write!(f, "{}", RoundText(i, r, self.outcome(i)))?;
        }
        for ev in &self.evidence {
            write!(f, "{ev}")?;
        }
        // An empty verdict means "nothing of at least the size the test can see" only where
        // the blocks had the power to see it (`identify::evidence::Power`).
        let power = &self.verdict.power;
        if self.can_tell() {
            writeln!(f, "missing: [{}]", names(&self.verdict.missing))?;
            if self.verdict.missing.is_empty() {
                writeln!(f, "  ({})", power.describe())?;
            }
        } else {
            writeln!(
                f,
                "missing: {NOT_ENOUGH_DATA} (found: [{}]); {}",
                names(&self.verdict.missing),
                power.describe()
            )?;
        }
        if let Some(u) = &self.verdict.unexplained {
            if self.unexplained_untold() {
                writeln!(f, "unexplained: {NOT_ENOUGH_DATA} whether structure remains")?;
            } else {
                write!(f, "{u}")?;
            }
        }
        writeln!(
            f,
            "final model: [{}], held-out RMS: {}",
            names(&self.verdict.final_effects),
            RmsText(&self.verdict.final_heldout_rms)
        )?;
        write!(f, "wall time {:.1} s", self.wall_seconds)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn units_read_as_written_by_hand() {
        assert_eq!(unit_text("kg*m*s^-1"), "kg·m/s");
        assert_eq!(unit_text("N*s/m"), "N·s/m");
        assert_eq!(unit_text("m^3/s"), "m³/s");
        assert_eq!(unit_text("kg*m^2*s^-2*K^-1"), "kg·m²/(s²·K)");
        assert_eq!(unit_text("s^-1"), "1/s");
        assert_eq!(unit_text("N"), "N");
        assert_eq!(unit_text("m^0.5"), "m^0.5");
    }

    #[test]
    fn every_signature_metric_has_its_regime() {
        // The names `signature_values` writes: the reversal and sliding ones must be found.
        assert_eq!(
            Regime::of_metric("hookload residual near reversal (|v| < 2 cm/s), RMS N"),
            Regime::NearReversal(NEAR_REVERSAL_MPS)
        );
        assert_eq!(
            Regime::of_metric("friction-level residual (residual·sign v), mean |N|"),
            Regime::Moving(NEAR_REVERSAL_MPS)
        );
        assert_eq!(Regime::of_metric("PT001 residual, RMS bar"), Regime::HeldOut);
        assert!(Regime::NearReversal(0.02).contains(0.3, -0.01));
        assert!(!Regime::NearReversal(0.02).contains(0.3, 0.05));
    }

    #[test]
    fn numbers_and_plurals_read_as_words() {
        assert_eq!(num(2.0), "2.000");
        assert_eq!(num(0.0064), "0.006400");
        assert_eq!(num(126.94), "126.9");
        assert_eq!(num(f64::NAN), "–");
        assert_eq!(plural(1, "parameter", "parameters"), "1 parameter");
        assert_eq!(plural(3, "parameter", "parameters"), "3 parameters");
    }

    #[test]
    fn the_largest_map_cell_is_the_regime() {
        let m = Map {
            stroke_edges: vec![0.0, 0.1, 0.2],
            rate_edges: vec![-0.1, 0.0, 0.1],
            mean: vec![vec![0.5, f64::NAN], vec![-3.0, 1.0]],
        };
        assert_eq!(
            Regime::of_map(&m),
            Some(Regime::Cell {
                stroke: (0.1, 0.2),
                rate: (-0.1, 0.0)
            })
        );
    }
}
