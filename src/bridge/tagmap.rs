//! The OPC UA tag map: which PLC node feeds which crowntwin channel, with scaling and units.
//!
//! ```toml
//! [time]                      # rig clock; optional (else the values' source timestamps)
//! node = "ns=2;s=Rig.t_s"
//!
//! [mode]                      # 0 follow, 1 fb, 2 ff, 3 ffb; optional (else follow)
//! node = "ns=2;s=Rig.mode"
//! write_node = "ns=2;s=Rig.mode_sp"       # only ever written when armed
//!
//! [alarms]                    # UInt32 alarm word; optional (else 0)
//! node = "ns=2;s=Rig.alarms"
//!
//! [setpoint]                  # torque setpoint write target; only ever written when armed
//! node = "ns=2;s=Rig.torque_sp_cmd"
//! unit = "Nm"                 # unit of the tag (Nm, kNm, mNm); raw = (Nm converted − offset) / scale
//! scale = 1.0
//! offset = 0.0
//!
//! [frame]                     # optional: one Double[14] node [t_s, 11 channels, mode, alarms]
//! node = "ns=2;s=Rig.frame"   # taken atomically; per-channel tags are then not subscribed
//!
//! [channels.wt002_hook_N]     # any of the 11 channel names; unmapped channels read NaN
//! node = "ns=2;s=Rig.WT002"
//! unit = "kN"                 # unit of the tag; converted to the channel's unit (N)
//! scale = 1.0                 # engineering = (raw × scale + offset) converted from `unit`
//! offset = 0.0
//! ```
//!
//! Node ids use the OPC UA string form: `ns=<u16>;i=<u32>`, `ns=<u16>;s=<text>`,
//! `ns=<u16>;g=<guid>`, `ns=<u16>;b=<base64>`, or without `ns=` for namespace 0.
//! [`TagMap::parse`] never panics on any input; every problem is a [`BridgeError::Config`].

use std::collections::BTreeMap;

use super::{BridgeError, CHANNELS, N_CHANNELS, channel_index};

/// A parsed OPC UA node id (string form), independent of the OPC UA crate.
#[derive(Debug, Clone, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum NodeRef {
    /// `ns=..;i=..`
    Numeric(u16, u32),
    /// `ns=..;s=..`
    String(u16, String),
    /// `ns=..;g=..` (kept as text, validated as 8-4-4-4-12 hex)
    Guid(u16, String),
    /// `ns=..;b=..` (kept as text)
    Opaque(u16, String),
}

/// A node id that is not of the OPC UA string form: the text and what is wrong.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum NodeIdError {
    /// `ns=` without `;<id>`.
    #[error("{text:?}: expected ns=<index>;<id>")]
    NoId {
        /// The node id as written.
        text: String,
    },
    /// A namespace index that is not a u16.
    #[error("{text:?}: namespace {ns:?} is not a u16")]
    Namespace {
        /// The node id as written.
        text: String,
        /// The namespace as written.
        ns: String,
    },
    /// No `i=`, `s=`, `g=` or `b=`.
    #[error("{text:?}: expected i=, s=, g= or b=")]
    NoKind {
        /// The node id as written.
        text: String,
    },
    /// A numeric id that is not a u32.
    #[error("{text:?}: numeric id {id:?} is not a u32")]
    Numeric {
        /// The node id as written.
        text: String,
        /// The id as written.
        id: String,
    },
    /// A guid that is not 8-4-4-4-12 hex digits.
    #[error("{text:?}: bad guid")]
    Guid {
        /// The node id as written.
        text: String,
    },
    /// An unknown kind, or an empty string or opaque id.
    #[error("{text:?}: expected i=, s=, g= or b= with an id")]
    Kind {
        /// The node id as written.
        text: String,
    },
}

impl NodeRef {
    /// Parse the OPC UA string form.
    pub fn parse(s: &str) -> Result<NodeRef, NodeIdError> {
        let s = s.trim();
        let text = || s.to_string();
        let (ns, rest) = match s.strip_prefix("ns=") {
            Some(r) => {
                let (n, rest) = r.split_once(';').ok_or_else(|| NodeIdError::NoId { text: text() })?;
                let ns = n.parse::<u16>().map_err(|_| NodeIdError::Namespace {
                    text: text(),
                    ns: n.to_string(),
                })?;
                (ns, rest)
            }
            None => (0, s),
        };
        let (kind, id) = rest
            .split_once('=')
            .ok_or_else(|| NodeIdError::NoKind { text: text() })?;
        match kind {
            "i" => id
                .parse::<u32>()
                .map(|i| NodeRef::Numeric(ns, i))
                .map_err(|_| NodeIdError::Numeric {
                    text: text(),
                    id: id.to_string(),
                }),
            "s" if !id.is_empty() => Ok(NodeRef::String(ns, id.to_string())),
            "g" => {
                let groups: Vec<&str> = id.split('-').collect();
                let lens = [8, 4, 4, 4, 12];
                let ok = groups.len() == 5
                    && groups
                        .iter()
                        .zip(lens)
                        .all(|(g, l)| g.len() == l && g.chars().all(|c| c.is_ascii_hexdigit()));
                if ok {
                    Ok(NodeRef::Guid(ns, id.to_string()))
                } else {
                    Err(NodeIdError::Guid { text: text() })
                }
            }
            "b" if !id.is_empty() => Ok(NodeRef::Opaque(ns, id.to_string())),
            _ => Err(NodeIdError::Kind { text: text() }),
        }
    }
}

impl std::fmt::Display for NodeRef {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            NodeRef::Numeric(ns, i) => write!(f, "ns={ns};i={i}"),
            NodeRef::String(ns, s) => write!(f, "ns={ns};s={s}"),
            NodeRef::Guid(ns, g) => write!(f, "ns={ns};g={g}"),
            NodeRef::Opaque(ns, b) => write!(f, "ns={ns};b={b}"),
        }
    }
}

/// Multiplicative factor from a tag unit to a channel's canonical unit, if known.
pub fn unit_factor(from: &str, to: &str) -> Option<f64> {
    if from == to {
        return Some(1.0);
    }
    let f = match (from, to) {
        ("mm", "m") => 1e-3,
        ("cm", "m") => 1e-2,
        ("mm/s", "m/s") => 1e-3,
        ("cm/s", "m/s") => 1e-2,
        ("mbar", "bar") => 1e-3,
        ("Pa", "bar") => 1e-5,
        ("kPa", "bar") => 1e-2,
        ("MPa", "bar") => 10.0,
        ("psi", "bar") => 0.068_947_572_931_7,
        ("kN", "N") => 1e3,
        ("daN", "N") => 10.0,
        ("rad/s", "rpm") => 60.0 / std::f64::consts::TAU,
        ("kNm", "Nm") => 1e3,
        ("mNm", "Nm") => 1e-3,
        _ => return None,
    };
    Some(f)
}

/// One channel's mapping.
#[derive(Debug, Clone, PartialEq)]
pub struct ChannelTag {
    /// Channel index in [`CHANNELS`].
    pub channel: usize,
    /// Source node.
    pub node: NodeRef,
    /// Unit of the tag value.
    pub unit: String,
    /// Raw scale.
    pub scale: f64,
    /// Raw offset (in the tag's unit).
    pub offset: f64,
    /// Unit conversion factor tag unit → channel unit.
    pub factor: f64,
}

impl ChannelTag {
    /// Engineering value in the channel's unit from a raw tag value.
    pub fn convert(&self, raw: f64) -> f64 {
        (raw * self.scale + self.offset) * self.factor
    }
    /// Raw tag value from an engineering value (the rig simulator serves raw values).
    pub fn invert(&self, eng: f64) -> f64 {
        (eng / self.factor - self.offset) / self.scale
    }
}

/// Unit, scale and offset of a tag: engineering = (raw × scale + offset) × factor.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Scaling {
    /// Raw scale.
    pub scale: f64,
    /// Raw offset (in the tag's unit).
    pub offset: f64,
    /// Unit conversion factor tag unit → canonical unit.
    pub factor: f64,
}

impl Default for Scaling {
    fn default() -> Self {
        Scaling {
            scale: 1.0,
            offset: 0.0,
            factor: 1.0,
        }
    }
}

impl Scaling {
    /// Raw tag value from an engineering value.
    pub fn invert(&self, eng: f64) -> f64 {
        (eng / self.factor - self.offset) / self.scale
    }
}

/// A validated tag map.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct TagMap {
    /// Rig-clock node [s].
    pub time: Option<NodeRef>,
    /// Mode node.
    pub mode: Option<NodeRef>,
    /// Mode write node (armed only).
    pub mode_write: Option<NodeRef>,
    /// Alarm word node.
    pub alarms: Option<NodeRef>,
    /// Torque setpoint write node (armed only).
    pub setpoint: Option<NodeRef>,
    /// Unit and scale of the setpoint node (the channel `drive_torque_sp_Nm`'s conversion).
    pub setpoint_scaling: Scaling,
    /// Atomic frame array node.
    pub frame: Option<NodeRef>,
    /// Per-channel tags, ordered by channel index.
    pub channels: Vec<ChannelTag>,
}

#[derive(serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct RawNode {
    node: String,
    write_node: Option<String>,
}

#[derive(serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct RawChannel {
    node: String,
    unit: Option<String>,
    scale: Option<f64>,
    offset: Option<f64>,
}

#[derive(serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct RawTagMap {
    time: Option<RawNode>,
    mode: Option<RawNode>,
    alarms: Option<RawNode>,
    setpoint: Option<RawChannel>,
    frame: Option<RawNode>,
    #[serde(default)]
    channels: BTreeMap<String, RawChannel>,
}

impl TagMap {
    /// Parse and validate a tag map; `origin` names the file in errors.
    pub fn parse(text: &str, origin: &str) -> Result<TagMap, BridgeError> {
        let err = |message: String| BridgeError::Config {
            path: origin.to_string(),
            message,
        };
        let raw: RawTagMap = toml::from_str(text).map_err(|e| err(e.to_string()))?;
        let node = |what: &str, s: &str| NodeRef::parse(s).map_err(|m| err(format!("{what}: {m}")));
        let mut m = TagMap::default();
        if let Some(t) = &raw.time {
            m.time = Some(node("time", &t.node)?);
        }
        if let Some(t) = &raw.mode {
            m.mode = Some(node("mode", &t.node)?);
            if let Some(w) = &t.write_node {
                m.mode_write = Some(node("mode.write_node", w)?);
            }
        }
        if let Some(t) = &raw.alarms {
            m.alarms = Some(node("alarms", &t.node)?);
        }
        if let Some(t) = &raw.setpoint {
            m.setpoint = Some(node("setpoint", &t.node)?);
            let unit = t.unit.clone().unwrap_or_else(|| "Nm".into());
            let factor = unit_factor(&unit, "Nm")
                .ok_or_else(|| err(format!("setpoint: cannot convert unit {unit:?} to \"Nm\"")))?;
            let scale = t.scale.unwrap_or(1.0);
            let offset = t.offset.unwrap_or(0.0);
            if !scale.is_finite() || scale == 0.0 || !offset.is_finite() {
                return Err(err("setpoint: scale must be finite and non-zero, offset finite".into()));
            }
            m.setpoint_scaling = Scaling { scale, offset, factor };
        }
        if let Some(t) = &raw.frame {
            m.frame = Some(node("frame", &t.node)?);
        }
        for (name, c) in &raw.channels {
            let channel = channel_index(name).ok_or_else(|| {
                err(format!(
                    "unknown channel {name:?}; channels are {}",
                    CHANNELS.map(|c| c.0).join(", ")
                ))
            })?;
            let canon = CHANNELS[channel].1;
            let unit = c.unit.clone().unwrap_or_else(|| canon.to_string());
            let factor = unit_factor(&unit, canon)
                .ok_or_else(|| err(format!("{name}: cannot convert unit {unit:?} to {canon:?}")))?;
            let scale = c.scale.unwrap_or(1.0);
            let offset = c.offset.unwrap_or(0.0);
            if !scale.is_finite() || scale == 0.0 || !offset.is_finite() {
                return Err(err(format!("{name}: scale must be finite and non-zero, offset finite")));
            }
            m.channels.push(ChannelTag {
                channel,
                node: node(name, &c.node)?,
                unit,
                scale,
                offset,
                factor,
            });
        }
        m.channels.sort_by_key(|c| c.channel);
        if m.frame.is_none() && m.channels.is_empty() {
            return Err(err("map at least one channel, or a [frame] node".into()));
        }
        // One node, one meaning.
        let mut seen = BTreeMap::new();
        let all = m
            .channels
            .iter()
            .map(|c| (CHANNELS[c.channel].0, &c.node))
            .chain(m.time.iter().map(|n| ("time", n)))
            .chain(m.mode.iter().map(|n| ("mode", n)))
            .chain(m.alarms.iter().map(|n| ("alarms", n)))
            .chain(m.frame.iter().map(|n| ("frame", n)));
        for (what, n) in all {
            if let Some(prev) = seen.insert(n.clone(), what) {
                return Err(err(format!("node {n} is mapped twice ({prev} and {what})")));
            }
        }
        // A write target is never a measured tag (a setpoint written onto a measurement would
        // corrupt what the bridge reads), and the two write targets are not one node.
        let writes = m
            .mode_write
            .iter()
            .map(|n| ("mode.write_node", n))
            .chain(m.setpoint.iter().map(|n| ("setpoint", n)));
        let mut written = BTreeMap::new();
        for (what, n) in writes {
            if let Some(read) = seen.get(n) {
                return Err(err(format!(
                    "{what} {n} is also the read node of {read}: a write target must not be a measured tag"
                )));
            }
            if let Some(prev) = written.insert(n.clone(), what) {
                return Err(err(format!("node {n} is the write target of both {prev} and {what}")));
            }
        }
        Ok(m)
    }

    /// Read and parse a tag-map file.
    pub fn load(path: impl AsRef<std::path::Path>) -> Result<TagMap, BridgeError> {
        let p = path.as_ref();
        let text = crate::data::input::read_text(p)?;
        TagMap::parse(&text, &p.display().to_string())
    }

    /// The default map of the rig simulator: every channel at `ns=<ns>;s=Rig.<channel>` in its
    /// own unit, plus time, mode, alarms, setpoint and frame nodes.
    pub fn default_for_namespace(ns: u16) -> TagMap {
        let s = |n: &str| NodeRef::String(ns, format!("Rig.{n}"));
        TagMap {
            time: Some(s("t_s")),
            mode: Some(s("mode")),
            mode_write: Some(s("mode_cmd")),
            alarms: Some(s("alarms")),
            setpoint: Some(s("torque_sp_cmd")),
            setpoint_scaling: Scaling::default(),
            frame: None,
            channels: (0..N_CHANNELS)
                .map(|i| ChannelTag {
                    channel: i,
                    node: s(CHANNELS[i].0),
                    unit: CHANNELS[i].1.into(),
                    scale: 1.0,
                    offset: 0.0,
                    factor: 1.0,
                })
                .collect(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn node_ids() {
        assert_eq!(NodeRef::parse("ns=2;i=7"), Ok(NodeRef::Numeric(2, 7)));
        assert_eq!(NodeRef::parse("i=85"), Ok(NodeRef::Numeric(0, 85)));
        assert_eq!(
            NodeRef::parse("ns=3;s=DB1.x=y"),
            Ok(NodeRef::String(3, "DB1.x=y".into()))
        );
        assert!(NodeRef::parse("ns=70000;i=1").is_err());
        assert!(NodeRef::parse("ns=1;q=1").is_err());
        assert!(NodeRef::parse("ns=1;g=1234").is_err());
    }

    #[test]
    fn kn_tag_converts_to_newton() {
        let m = TagMap::parse(
            "[channels.wt002_hook_N]\nnode = \"ns=2;s=WT002\"\nunit = \"kN\"\nscale = 2.0\noffset = 0.5\n",
            "t",
        )
        .expect("valid map");
        let c = &m.channels[0];
        assert_eq!(c.channel, 7);
        assert!((c.convert(1.0) - 2500.0).abs() < 1e-9);
        assert!((c.invert(c.convert(0.3)) - 0.3).abs() < 1e-12);
    }

    #[test]
    fn bad_maps_are_errors() {
        for t in [
            "",
            "[channels.nope]\nnode=\"i=1\"",
            "[channels.wt002_hook_N]\nnode=\"i=1\"\nunit=\"kg\"",
            "[channels.wt002_hook_N]\nnode=\"i=1\"\n[channels.wt001_rack_N]\nnode=\"i=1\"",
            "[channels.wt002_hook_N]\nnode=\"i=1\"\nscale=0.0",
            "x = 1",
        ] {
            assert!(TagMap::parse(t, "t").is_err(), "{t:?} accepted");
        }
    }
}
