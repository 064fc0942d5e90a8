//! Configuration files of `crowntwin bridge` and `crowntwin rig-sim` (TOML, clap-free).
//!
//! Relative paths inside a config file (tag map, replay log, PKI directories) are resolved
//! against the directory of that file by [`BridgeConfig::load`] / [`RigSimConfig::load`].

use std::path::{Path, PathBuf};

use super::BridgeError;
use super::record::RecorderConfig;
use super::udp::{UdpSenderConfig, UdpSourceConfig};

/// Which source the bridge reads.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum SourceConfig {
    /// The fast UDP datagram stream (`[udp]`).
    #[default]
    Udp,
    /// The PLC's OPC UA server (`[opcua]`).
    Opcua,
    /// A CSV or MCAP log (`[replay]`).
    Replay,
}

/// Replay settings.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ReplayConfig {
    /// The `.csv` rig log or `.mcap` recording.
    pub path: PathBuf,
    /// Speed factor: 1 = real time, 10 = ten times faster, `inf` = as fast as possible.
    pub speed: f64,
    /// Start again at the end (rig-sim only).
    pub repeat: bool,
}

impl Default for ReplayConfig {
    fn default() -> Self {
        ReplayConfig {
            path: PathBuf::new(),
            speed: 1.0,
            repeat: false,
        }
    }
}

/// OPC UA client settings (`[opcua]` in `bridge.toml`).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct OpcUaClientConfig {
    /// Discovery endpoint URL of the server.
    pub endpoint: String,
    /// Tag-map file.
    pub tagmap: PathBuf,
    /// `"best"` (default): the strongest policy and mode the server offers for our identity;
    /// `"none"`; or `"<policy>:<mode>"`, e.g. `"Basic256Sha256:SignAndEncrypt"`.
    pub security: String,
    /// Refuse endpoints weaker than this: `"none"`, `"sign"` (the default) or
    /// `"sign_and_encrypt"`.
    pub min_security: String,
    /// User name (user/password identity); anonymous when absent.
    pub user: Option<String>,
    /// Password (prefer `password_env`).
    pub password: Option<String>,
    /// Environment variable holding the password.
    pub password_env: Option<String>,
    /// X.509 user identity: certificate (DER) path.
    pub user_cert: Option<PathBuf>,
    /// X.509 user identity: private key (PEM) path.
    pub user_key: Option<PathBuf>,
    /// Client PKI directory (own certificate, trusted and rejected server certificates).
    pub pki_dir: PathBuf,
    /// Create a self-signed application certificate if the PKI has none.
    pub create_keypair: bool,
    /// Trust any server certificate (loopback tests only; off by default).
    pub trust_server_certs: bool,
    /// Subscription publishing interval [ms].
    pub publish_interval_ms: u64,
    /// Monitored-item sampling interval [ms]; 0 = every change the server reports.
    pub sampling_interval_ms: f64,
    /// Monitored-item queue size (values kept between publishes).
    pub queue_size: u32,
    /// First reconnect delay [ms]; doubles up to `retry_max_ms`.
    pub retry_initial_ms: u64,
    /// Longest reconnect delay [ms].
    pub retry_max_ms: u64,
}

impl Default for OpcUaClientConfig {
    fn default() -> Self {
        OpcUaClientConfig {
            endpoint: "opc.tcp://127.0.0.1:4840/".into(),
            tagmap: PathBuf::from("tagmap.toml"),
            security: "best".into(),
            min_security: "sign".into(),
            user: None,
            password: None,
            password_env: None,
            user_cert: None,
            user_key: None,
            pki_dir: PathBuf::from("pki/client"),
            create_keypair: true,
            trust_server_certs: false,
            publish_interval_ms: 20,
            sampling_interval_ms: 0.0,
            queue_size: 64,
            retry_initial_ms: 200,
            retry_max_ms: 5000,
        }
    }
}

/// What a user of the rig simulator's server may do.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum UserRole {
    /// Read and subscribe only (the default).
    #[default]
    Read,
    /// Also write the command nodes (torque setpoint, mode).
    Write,
}

/// A user of the rig simulator's OPC UA server. Users log in only on Sign or SignAndEncrypt
/// endpoints (never over security None); only `role = "write"` may write.
#[derive(Debug, Clone, PartialEq, Default, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OpcUaUser {
    /// User name.
    pub user: String,
    /// Password (prefer `password_env`: a config file is not a secret store).
    #[serde(default)]
    pub password: String,
    /// Environment variable holding the password; the user is not offered while it is unset.
    #[serde(default)]
    pub password_env: Option<String>,
    /// What the user may do.
    #[serde(default)]
    pub role: UserRole,
}

/// An X.509 user of the rig simulator's OPC UA server (Sign or SignAndEncrypt endpoints only).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OpcUaX509User {
    /// User name.
    pub user: String,
    /// The user's certificate (DER).
    pub cert: PathBuf,
    /// What the user may do.
    #[serde(default)]
    pub role: UserRole,
}

/// OPC UA server settings of the rig simulator (`[opcua]` in `rig-sim.toml`).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct OpcUaServerConfig {
    /// Serve OPC UA at all.
    pub enabled: bool,
    /// Listen address; loopback by default. Port 0 picks a free port.
    pub bind: String,
    /// Namespace URI of the rig's nodes (the first custom namespace, index 2).
    pub namespace_uri: String,
    /// Offer the anonymous identity (read-only, on every endpoint).
    pub anonymous: bool,
    /// User/password identities.
    pub users: Vec<OpcUaUser>,
    /// X.509 certificate identities.
    pub x509_users: Vec<OpcUaX509User>,
    /// Offered security: any of `none`, `basic256sha256`, `aes128sha256rsaoaep`,
    /// `aes256sha256rsapss` (each secure one in Sign and SignAndEncrypt).
    pub security: Vec<String>,
    /// Server PKI directory.
    pub pki_dir: PathBuf,
    /// Trust any client certificate (the simulator's loopback default).
    pub trust_client_certs: bool,
    /// Fastest publishing interval the server grants [ms].
    pub min_publish_interval_ms: u64,
    /// Largest monitored-item queue the server grants.
    pub max_queue_size: usize,
}

impl Default for OpcUaServerConfig {
    fn default() -> Self {
        OpcUaServerConfig {
            enabled: true,
            bind: "127.0.0.1:4840".into(),
            namespace_uri: "urn:crowntwin:rig".into(),
            anonymous: true,
            users: Vec::new(),
            x509_users: Vec::new(),
            security: vec!["none".into(), "basic256sha256".into(), "aes256sha256rsapss".into()],
            pki_dir: PathBuf::from("pki/server"),
            trust_client_certs: true,
            min_publish_interval_ms: 10,
            max_queue_size: 1000,
        }
    }
}

/// `bridge.toml`: what to read, how to record, whether writing is armed.
#[derive(Debug, Clone, PartialEq, Default, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct BridgeConfig {
    /// Which source.
    pub source: SourceConfig,
    /// UDP receiver.
    pub udp: UdpSourceConfig,
    /// OPC UA client.
    pub opcua: OpcUaClientConfig,
    /// Replay.
    pub replay: ReplayConfig,
    /// Recorder.
    pub record: RecorderConfig,
    /// Writes to the rig allowed (set by `--arm`; never default).
    pub armed: bool,
    /// Stop after this many seconds (none = until stopped).
    pub duration_s: Option<f64>,
    /// Stop after this many frames.
    pub max_frames: Option<u64>,
}

/// UDP sender settings of the rig simulator.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RigSimUdpConfig {
    /// Send the UDP stream at all.
    pub enabled: bool,
    /// Sender socket and target.
    #[serde(flatten)]
    pub sender: UdpSenderConfig,
}

impl Default for RigSimUdpConfig {
    fn default() -> Self {
        RigSimUdpConfig {
            enabled: true,
            sender: UdpSenderConfig::default(),
        }
    }
}

/// What the rig simulator serves.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum RigSimSource {
    /// A rig log or recording (`[replay]`).
    #[default]
    Replay,
    /// The twin's own plant running a scene (`[plant]`).
    Plant,
}

/// The simulated plant the rig simulator serves (`[plant]` in `rig-sim.toml`).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PlantConfig {
    /// Scene file (`scenes/*.toml`): rig, wave, controller, sensors, duration.
    pub scene: PathBuf,
    /// Speed factor: 1 = real time, `inf` = as fast as possible.
    pub speed: f64,
}

impl Default for PlantConfig {
    fn default() -> Self {
        PlantConfig {
            scene: PathBuf::new(),
            speed: 1.0,
        }
    }
}

/// `rig-sim.toml`: what to serve and how.
#[derive(Debug, Clone, PartialEq, Default, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RigSimConfig {
    /// What to serve: `"replay"` (default) or `"plant"`.
    pub source: RigSimSource,
    /// The log served by `source = "replay"` (see `run::rig_sim_source`).
    pub replay: ReplayConfig,
    /// The scene served by `source = "plant"`.
    pub plant: PlantConfig,
    /// UDP sender.
    pub udp: RigSimUdpConfig,
    /// OPC UA server.
    pub opcua: OpcUaServerConfig,
    /// Stop after this many seconds.
    pub duration_s: Option<f64>,
    /// Stop after this many frames.
    pub max_frames: Option<u64>,
}

fn read(path: &Path) -> Result<String, BridgeError> {
    Ok(crate::data::input::read_text(path)?)
}

/// A config's path: `~/…` under the user's home folder (`$HOME`; the temporary folder without
/// one), so a shipped config can keep what it writes (certificates) out of the checkout; other
/// relative paths relative to the config file's folder `base`.
fn resolve(base: &Path, p: &mut PathBuf) {
    if let Ok(rest) = p.strip_prefix("~") {
        let home = std::env::var_os("HOME")
            .filter(|h| !h.is_empty())
            .map_or_else(std::env::temp_dir, PathBuf::from);
        *p = home.join(rest);
    } else if !p.as_os_str().is_empty() && p.is_relative() {
        *p = base.join(&*p);
    }
}

fn parse<T: serde::de::DeserializeOwned>(text: &str, origin: &str) -> Result<T, BridgeError> {
    toml::from_str(text).map_err(|e| BridgeError::Config {
        path: origin.into(),
        message: e.to_string(),
    })
}

/// Largest `duration_s` of a bridge or simulator run (1 year).
pub const MAX_DURATION_S: f64 = 3.2e7;
/// Largest replay `speed` other than `inf` (as fast as possible).
pub const MAX_SPEED: f64 = 1e6;

fn check_duration(origin: &str, d: Option<f64>) -> Result<(), BridgeError> {
    if let Some(d) = d
        && !(d.is_finite() && (0.0..=MAX_DURATION_S).contains(&d))
    {
        return Err(BridgeError::Config {
            path: origin.into(),
            message: format!("duration_s = {d} must be in [0, {MAX_DURATION_S:e}] s"),
        });
    }
    Ok(())
}

fn check_speed(origin: &str, what: &str, v: f64) -> Result<(), BridgeError> {
    if !(v == f64::INFINITY || (v > 0.0 && v <= MAX_SPEED)) {
        return Err(BridgeError::Config {
            path: origin.into(),
            message: format!("{what} = {v} must be in (0, {MAX_SPEED:e}] or inf (as fast as possible)"),
        });
    }
    Ok(())
}

impl BridgeConfig {
    /// Parse from TOML text (paths stay as written) and check the bounds.
    pub fn parse(text: &str, origin: &str) -> Result<Self, BridgeError> {
        let c: Self = parse(text, origin)?;
        c.validate().map_err(|e| match e {
            BridgeError::Config { path, message } => BridgeError::Config {
                path: origin.into(),
                message: format!("{path} {message}"),
            },
            e => e,
        })?;
        Ok(c)
    }

    /// Checks every bound of the config (durations, rates, sizes); errors name the field.
    pub fn validate(&self) -> Result<(), BridgeError> {
        check_duration("<bridge>", self.duration_s)?;
        check_speed("[replay]", "speed", self.replay.speed)?;
        self.record.validate()?;
        self.udp.validate()?;
        Ok(())
    }

    /// The files this config makes a bridge read (tag map, replay log, identity files): what a
    /// recording must never replace.
    pub fn input_files(&self) -> Vec<PathBuf> {
        let mut v = vec![self.opcua.tagmap.clone(), self.replay.path.clone()];
        v.extend(self.opcua.user_cert.iter().cloned());
        v.extend(self.opcua.user_key.iter().cloned());
        v.retain(|p| !p.as_os_str().is_empty());
        v
    }

    /// Load a file and resolve its relative paths against its directory.
    pub fn load(path: impl AsRef<Path>) -> Result<Self, BridgeError> {
        let path = path.as_ref();
        let mut c = Self::parse(&read(path)?, &path.display().to_string())?;
        let base = path.parent().unwrap_or(Path::new("."));
        resolve(base, &mut c.opcua.tagmap);
        resolve(base, &mut c.opcua.pki_dir);
        resolve(base, &mut c.replay.path);
        if let Some(p) = c.opcua.user_cert.as_mut() {
            resolve(base, p);
        }
        if let Some(p) = c.opcua.user_key.as_mut() {
            resolve(base, p);
        }
        Ok(c)
    }
}

impl RigSimConfig {
    /// Pacing of the served frames, × real time.
    pub fn speed(&self) -> f64 {
        match self.source {
            RigSimSource::Replay => self.replay.speed,
            RigSimSource::Plant => self.plant.speed,
        }
    }

    /// Parse from TOML text (paths stay as written) and check the bounds.
    pub fn parse(text: &str, origin: &str) -> Result<Self, BridgeError> {
        let c: Self = parse(text, origin)?;
        c.validate().map_err(|e| match e {
            BridgeError::Config { path, message } => BridgeError::Config {
                path: origin.into(),
                message: format!("{path} {message}"),
            },
            e => e,
        })?;
        Ok(c)
    }

    /// Checks every bound of the config; errors name the field.
    pub fn validate(&self) -> Result<(), BridgeError> {
        check_duration("<rig-sim>", self.duration_s)?;
        // One name, one user: a login must not depend on which of two entries is found first.
        // A name may have a password and a certificate identity, with one role.
        let mut names: std::collections::BTreeMap<(&str, &str), ()> = std::collections::BTreeMap::new();
        let mut roles: std::collections::BTreeMap<&str, (UserRole, &str)> = std::collections::BTreeMap::new();
        let all = self
            .opcua
            .users
            .iter()
            .map(|u| (u.user.as_str(), u.role, "[[opcua.users]]"))
            .chain(
                self.opcua
                    .x509_users
                    .iter()
                    .map(|u| (u.user.as_str(), u.role, "[[opcua.x509_users]]")),
            );
        for (name, role, table) in all {
            let bad = |message: String| BridgeError::Config {
                path: table.into(),
                message,
            };
            if name.trim().is_empty() {
                return Err(bad("user must not be empty".into()));
            }
            if names.insert((name, table), ()).is_some() {
                return Err(bad(format!("user {name:?} is defined twice")));
            }
            if let Some((r, prev)) = roles.insert(name, (role, table))
                && r != role
            {
                return Err(bad(format!(
                    "user {name:?} has role {role:?} here and {r:?} in {prev}: one user, one role"
                )));
            }
        }
        check_speed("[replay]", "speed", self.replay.speed)?;
        check_speed("[plant]", "speed", self.plant.speed)?;
        Ok(())
    }

    /// Load a file and resolve its relative paths against its directory.
    pub fn load(path: impl AsRef<Path>) -> Result<Self, BridgeError> {
        let path = path.as_ref();
        let mut c = Self::parse(&read(path)?, &path.display().to_string())?;
        let base = path.parent().unwrap_or(Path::new("."));
        resolve(base, &mut c.replay.path);
        resolve(base, &mut c.plant.scene);
        resolve(base, &mut c.opcua.pki_dir);
        for u in &mut c.opcua.x509_users {
            resolve(base, &mut u.cert);
        }
        Ok(c)
    }
}
