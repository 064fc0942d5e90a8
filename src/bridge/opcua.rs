//! OPC UA (async-opcua 0.19): the client [`OpcUaSource`] and the rig simulator's
//! [`OpcUaRigServer`].
//!
//! # Client
//! Runs on its own tokio runtime (one worker thread) and hands frames to the blocking
//! [`FrameSource::next`] through a bounded channel. It reads the server's endpoints, picks the
//! strongest one it supports for its identity — first by mode (SignAndEncrypt, Sign, None),
//! then by policy (Aes256Sha256RsaPss, Aes128Sha256RsaOaep, Basic256Sha256, Basic256,
//! Basic128Rsa15, None), the server's `security_level` breaking ties — refuses anything under
//! `min_security`, and subscribes to the tag map's nodes. Reconnection: when the connection is lost (or the first connection
//! fails) the client backs off exponentially (`retry_initial_ms` doubling to `retry_max_ms`),
//! then builds a fresh session and subscription. async-opcua's own session retry is switched
//! off so that there is one policy, and a restarted server (whose old session and subscriptions
//! are gone) is handled like a network drop. Every reconnect is counted.
//!
//! # Frames from tags
//! With a `[frame]` node the frame arrives atomically as `Double[14]` =
//! `[t_s, 11 channels, mode, alarms]`. With per-channel tags, values are grouped by source
//! timestamp (the rig simulator stamps all tags of one frame with one time, as a PLC does per
//! scan). A scan may arrive split over two notifications, so the newest group is held until a
//! newer timestamp arrives, or for `2 × publish_interval + 20 ms`; each group updates the latest
//! values (sample and hold — OPC UA reports only changes, and -0.0 is no change from 0.0) and
//! gives one frame. Nothing is emitted until every subscribed tag has reported once, and a value
//! with a bad status becomes NaN, never an old value.

use std::collections::{BTreeMap, HashMap};
use std::net::SocketAddr;
use std::str::FromStr;
use std::sync::mpsc::{Receiver, RecvTimeoutError, SyncSender, TrySendError};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use opcua::client::{ClientBuilder, IdentityToken, MonitoredItemMap, OnSubscriptionNotificationCore, Session};
use opcua::crypto::SecurityPolicy;
use opcua::server::address_space::{AccessLevel, VariableBuilder};
use opcua::server::diagnostics::NamespaceMetadata;
use opcua::server::node_manager::memory::{
    InMemoryNodeManager, SimpleNodeManager, SimpleNodeManagerImpl, simple_node_manager,
};
use opcua::server::{ANONYMOUS_USER_TOKEN_ID, ServerBuilder, ServerHandle, ServerUserToken};
use opcua::types::{
    AttributeId, DataChangeNotification, DataTypeId, DataValue, DateTime, EndpointDescription, MessageSecurityMode,
    MonitoredItemCreateRequest, MonitoringMode, MonitoringParameters, NodeId, NotificationMessage, ObjectId,
    ReadValueId, StatusCode, TimestampsToReturn, UserTokenType, WriteValue,
};

/// The OPC UA value type of [`OpcUaSource::write_raw`].
pub use opcua::types::Variant;

use super::clock::{ClockOffsetEstimator, unix_now_ns};
use super::config::{OpcUaClientConfig, OpcUaServerConfig};
use super::tagmap::{NodeRef, TagMap};
use super::{BridgeError, BridgeStats, CHANNELS, Frame, FrameSource, Mode, N_CHANNELS};
use super::{StatsCounters, StopFlag};

/// Length of the atomic frame array: t_s, 11 channels, mode, alarms.
pub const FRAME_ARRAY_LEN: usize = N_CHANNELS + 3;

fn ua_err(context: &str, e: impl std::fmt::Display) -> BridgeError {
    BridgeError::OpcUa(format!("{context}: {e}"))
}

/// Convert a tag-map node reference to an OPC UA node id.
pub fn node_id(n: &NodeRef) -> Result<NodeId, BridgeError> {
    NodeId::from_str(&n.to_string()).map_err(|e| ua_err(&format!("node id {n}"), format!("{e:?}")))
}

/// DateTime (100 ns ticks since 1601) to ns since the UNIX epoch.
pub fn datetime_to_unix_ns(d: &DateTime) -> i64 {
    const EPOCH_DIFF_TICKS: i64 = 116_444_736_000_000_000;
    (d.ticks() - EPOCH_DIFF_TICKS).saturating_mul(100)
}

fn variant_f64(v: &Variant) -> Option<f64> {
    Some(match v {
        Variant::Double(x) => *x,
        Variant::Float(x) => *x as f64,
        Variant::Int16(x) => *x as f64,
        Variant::Int32(x) => *x as f64,
        Variant::Int64(x) => *x as f64,
        Variant::UInt16(x) => *x as f64,
        Variant::UInt32(x) => *x as f64,
        Variant::UInt64(x) => *x as f64,
        Variant::Byte(x) => *x as f64,
        Variant::SByte(x) => *x as f64,
        Variant::Boolean(x) => f64::from(u8::from(*x)),
        _ => return None,
    })
}

fn policy_rank(p: SecurityPolicy) -> u8 {
    match p {
        SecurityPolicy::Aes256Sha256RsaPss => 5,
        SecurityPolicy::Aes128Sha256RsaOaep => 4,
        SecurityPolicy::Basic256Sha256 => 3,
        SecurityPolicy::Basic256 => 2,
        SecurityPolicy::Basic128Rsa15 => 1,
        _ => 0,
    }
}

fn mode_rank(m: MessageSecurityMode) -> u8 {
    match m {
        MessageSecurityMode::SignAndEncrypt => 2,
        MessageSecurityMode::Sign => 1,
        _ => 0,
    }
}

fn min_mode_rank(s: &str) -> Result<u8, BridgeError> {
    match s.to_ascii_lowercase().as_str() {
        "none" | "" => Ok(0),
        "sign" => Ok(1),
        "sign_and_encrypt" | "signandencrypt" => Ok(2),
        other => Err(BridgeError::Config {
            path: "[opcua]".into(),
            message: format!("min_security {other:?}: use none, sign or sign_and_encrypt"),
        }),
    }
}

/// Pick the endpoint to use: the strongest supported one that offers our identity type.
/// `security` = `"best"`, `"none"` or `"<policy>:<mode>"`.
pub fn choose_endpoint(
    endpoints: &[EndpointDescription],
    security: &str,
    min_security: &str,
    token: UserTokenType,
) -> Result<EndpointDescription, BridgeError> {
    let min = min_mode_rank(min_security)?;
    let offers_token = |e: &EndpointDescription| {
        e.user_identity_tokens
            .as_ref()
            .is_some_and(|ts| ts.iter().any(|t| t.token_type == token))
    };
    let want: Option<(SecurityPolicy, MessageSecurityMode)> = match security {
        "best" => None,
        "none" => Some((SecurityPolicy::None, MessageSecurityMode::None)),
        s => {
            let (p, m) = s.split_once(':').ok_or_else(|| BridgeError::Config {
                path: "[opcua]".into(),
                message: format!("security {s:?}: use best, none or <policy>:<mode>"),
            })?;
            let p = SecurityPolicy::from_str(p)
                .ok()
                .filter(|p| *p != SecurityPolicy::Unknown)
                .ok_or_else(|| BridgeError::Config {
                    path: "[opcua]".into(),
                    message: format!("unknown security policy {p:?}"),
                })?;
            let m = match m {
                "None" => MessageSecurityMode::None,
                "Sign" => MessageSecurityMode::Sign,
                "SignAndEncrypt" => MessageSecurityMode::SignAndEncrypt,
                _ => {
                    return Err(BridgeError::Config {
                        path: "[opcua]".into(),
                        message: format!("mode {m:?}: use None, Sign or SignAndEncrypt"),
                    });
                }
            };
            Some((p, m))
        }
    };
    endpoints
        .iter()
        .filter(|e| {
            let p = SecurityPolicy::from_uri(e.security_policy_uri.as_ref());
            p != SecurityPolicy::Unknown
                && offers_token(e)
                && mode_rank(e.security_mode) >= min
                && want.is_none_or(|(wp, wm)| wp == p && wm == e.security_mode)
        })
        .max_by_key(|e| {
            let p = SecurityPolicy::from_uri(e.security_policy_uri.as_ref());
            (mode_rank(e.security_mode), policy_rank(p), e.security_level)
        })
        .cloned()
        .ok_or_else(|| {
            let offered: Vec<String> = endpoints
                .iter()
                .map(|e| format!("{}:{:?}", e.security_policy_uri, e.security_mode))
                .collect();
            BridgeError::OpcUa(format!(
                "no endpoint matches security={security} min={min_security} for a {token:?} identity; server offers {offered:?}"
            ))
        })
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Role {
    Channel(usize),
    Time,
    Mode,
    Alarms,
    FrameArray,
}

/// A frame with its OPC UA timing.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TimedFrame {
    /// The frame.
    pub frame: Frame,
    /// Source timestamp of its values, ns since the UNIX epoch (0 if absent).
    pub source_unix_ns: i64,
    /// PC receive time, ns since the UNIX epoch.
    pub rx_unix_ns: i64,
}

/// What the subscription callback hands to the consumer thread.
enum Msg {
    /// A fresh subscription (first or after a reconnect): forget the old state.
    NewSubscription,
    /// Values of one source timestamp from one notification.
    Group {
        ts: i64,
        rx: i64,
        items: Vec<(Role, DataValue)>,
    },
    /// An atomic frame from the `[frame]` array node.
    Array(TimedFrame),
}

/// Subscription callback: sorts each notification into timestamp groups (cheap, on the tokio
/// thread); the frames are put together on the consumer side ([`Assembly`]).
struct Notifier {
    roles: HashMap<NodeId, Role>,
    tx: SyncSender<Msg>,
    stats: Arc<StatsCounters>,
    missing: Arc<std::sync::atomic::AtomicU64>,
}

impl Notifier {
    fn send(&self, m: Msg) {
        match self.tx.try_send(m) {
            Ok(()) => {}
            // Consumer too slow: the values are lost, and counted.
            Err(TrySendError::Full(_)) | Err(TrySendError::Disconnected(_)) => {
                self.missing.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
            }
        }
    }

    fn frame_from_array(dv: &DataValue) -> Option<Frame> {
        let Some(Variant::Array(a)) = dv.value.as_ref() else {
            return None;
        };
        if a.values.len() != FRAME_ARRAY_LEN {
            return None;
        }
        let x: Vec<f64> = a.values.iter().filter_map(variant_f64).collect();
        if x.len() != FRAME_ARRAY_LEN || !(x[0].is_finite() && x[0].abs() <= crate::data::MAX_TIME_S) {
            return None;
        }
        let mut values = [0.0; N_CHANNELS];
        values.copy_from_slice(&x[1..=N_CHANNELS]);
        // Infinite or absurd values are not measurements: "not measured" (NaN), as in the rig
        // log (a recording holding them could not be read back).
        for v in &mut values {
            if !crate::data::plausible(*v) {
                *v = f64::NAN;
            }
        }
        let m = x[N_CHANNELS + 1];
        if !(0.0..=3.0).contains(&m) {
            return None;
        }
        let mode = Mode::from_u8(m as u8)?;
        let alarms = x[N_CHANNELS + 2];
        if !(0.0..=u32::MAX as f64).contains(&alarms) {
            return None;
        }
        Some(Frame {
            t_s: x[0],
            values,
            mode,
            alarms: alarms as u32,
        })
    }
}

impl OnSubscriptionNotificationCore for Notifier {
    fn on_subscription_notification(
        &mut self,
        notification: NotificationMessage,
        monitored_items: MonitoredItemMap<'_>,
    ) {
        let rx = unix_now_ns();
        let Some(data) = notification.notification_data else {
            return;
        };
        let mut groups: BTreeMap<i64, Vec<(Role, DataValue)>> = BTreeMap::new();
        for obj in data {
            let Some(dcn) = obj.into_inner_as::<DataChangeNotification>() else {
                continue;
            };
            for item in dcn.monitored_items.into_iter().flatten() {
                StatsCounters::bump(&self.stats.received);
                let Some(mi) = monitored_items.get(item.client_handle) else {
                    StatsCounters::bump(&self.stats.malformed);
                    continue;
                };
                let Some(role) = self.roles.get(&mi.item_to_monitor().node_id).copied() else {
                    continue;
                };
                // The server's queue overflowed: older values of this item were discarded.
                if item.value.status.is_some_and(|s| s.overflow()) {
                    self.missing.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                }
                let ts = item
                    .value
                    .source_timestamp
                    .as_ref()
                    .map(datetime_to_unix_ns)
                    .unwrap_or(0);
                groups.entry(ts).or_default().push((role, item.value));
            }
        }
        for (ts, items) in groups {
            let mut rest = Vec::new();
            for (role, dv) in items {
                if role == Role::FrameArray {
                    match Self::frame_from_array(&dv) {
                        Some(frame) => self.send(Msg::Array(TimedFrame {
                            frame,
                            source_unix_ns: ts,
                            rx_unix_ns: rx,
                        })),
                        None => StatsCounters::bump(&self.stats.malformed),
                    }
                } else {
                    rest.push((role, dv));
                }
            }
            if !rest.is_empty() {
                self.send(Msg::Group { ts, rx, items: rest });
            }
        }
    }
}

/// Puts frames together from timestamp groups (consumer side).
///
/// The values of one PLC scan share one source timestamp but may arrive split over two
/// notifications, so the newest group is held until a newer timestamp arrives, or until
/// `hold` passes without one. Until every subscribed tag has reported once, nothing is
/// emitted (no NaN for "not heard yet").
struct Assembly {
    map: Arc<TagMap>,
    n_roles: usize,
    seen: Vec<Role>,
    current: Frame,
    /// (source ts, receive time) of the group being collected.
    pending: Option<(i64, i64)>,
    last_emitted: i64,
    offset: ClockOffsetEstimator,
}

impl Assembly {
    fn new(map: Arc<TagMap>) -> Self {
        let n_roles = if map.frame.is_some() {
            1
        } else {
            map.channels.len()
                + usize::from(map.time.is_some())
                + usize::from(map.mode.is_some())
                + usize::from(map.alarms.is_some())
        };
        Assembly {
            map,
            n_roles,
            seen: Vec::new(),
            current: Frame {
                values: [f64::NAN; N_CHANNELS],
                ..Frame::default()
            },
            pending: None,
            last_emitted: i64::MIN,
            offset: ClockOffsetEstimator::new(10.0),
        }
    }

    fn synced(&self) -> bool {
        self.seen.len() >= self.n_roles
    }

    fn apply(&mut self, role: Role, dv: &DataValue, stats: &StatsCounters) {
        if !self.seen.contains(&role) {
            self.seen.push(role);
        }
        let good = dv.status.is_none_or(|s| s.is_good());
        let v = if good {
            dv.value.as_ref().and_then(variant_f64)
        } else {
            None
        };
        if good && v.is_none() {
            StatsCounters::bump(&stats.malformed);
        }
        match role {
            Role::Channel(i) => {
                let tag = self.map.channels.iter().find(|c| c.channel == i);
                // A non-finite or absurd value (raw or after scaling; data::plausible) is rejected here, counted, and
                // stands as "not measured" (NaN) in the frame, as in the rig log.
                self.current.values[i] = match (v, tag) {
                    (Some(raw), Some(t)) => {
                        let x = t.convert(raw);
                        let ok = crate::data::plausible(x);
                        if !ok {
                            StatsCounters::bump(&stats.malformed);
                        }
                        if ok { x } else { f64::NAN }
                    }
                    _ => f64::NAN,
                };
            }
            Role::Time => match v.filter(|t| t.is_finite() && t.abs() <= crate::data::MAX_TIME_S) {
                Some(t) => self.current.t_s = t,
                None => StatsCounters::bump(&stats.malformed),
            },
            Role::Mode => match v.filter(|m| (0.0..=3.0).contains(m)) {
                Some(m) => self.current.mode = Mode::from_u8(m as u8).unwrap_or_default(),
                None => StatsCounters::bump(&stats.malformed),
            },
            Role::Alarms => {
                if let Some(a) = v.filter(|a| (0.0..=u32::MAX as f64).contains(a)) {
                    self.current.alarms = a as u32;
                }
            }
            Role::FrameArray => {}
        }
    }

    /// The pending frame as it stands, if it may be emitted.
    fn take_pending(&mut self) -> Option<TimedFrame> {
        let (ts, rx) = self.pending.take()?;
        if !self.synced() {
            return None;
        }
        self.last_emitted = ts;
        let mut f = self.current;
        if self.map.time.is_none() {
            f.t_s = ts as f64 * 1e-9;
        }
        Some(TimedFrame {
            frame: f,
            source_unix_ns: ts,
            rx_unix_ns: rx,
        })
    }

    /// Feed one message; returns a finished frame if one is complete.
    fn feed(&mut self, m: Msg, stats: &StatsCounters) -> Option<TimedFrame> {
        match m {
            Msg::NewSubscription => {
                let map = self.map.clone();
                *self = Assembly::new(map);
                None
            }
            Msg::Array(tf) => {
                if tf.source_unix_ns != 0 && tf.source_unix_ns <= self.last_emitted {
                    StatsCounters::bump(&stats.duplicates);
                    return None;
                }
                self.last_emitted = tf.source_unix_ns;
                self.seen = vec![Role::FrameArray];
                self.current = tf.frame;
                Some(tf)
            }
            Msg::Group { ts, rx, items } => {
                if ts != 0 && ts <= self.last_emitted {
                    // Already emitted that scan: a replay after a reconnect, or a straggler.
                    StatsCounters::bump(&stats.duplicates);
                    return None;
                }
                let out = match self.pending {
                    Some((p, _)) if ts == p && ts != 0 => None,
                    Some((p, _)) if ts != 0 && ts < p => {
                        StatsCounters::bump(&stats.out_of_order);
                        return None;
                    }
                    Some(_) => self.take_pending(),
                    None => None,
                };
                for (role, dv) in &items {
                    self.apply(*role, dv, stats);
                }
                if self.pending.is_none() {
                    self.pending = Some((ts, rx));
                }
                out
            }
        }
    }
}

struct Shared {
    session: Mutex<Option<Arc<Session>>>,
    error: Mutex<Option<String>>,
    chosen: Mutex<Option<String>>,
}

/// OPC UA client source: subscribes to the tag map and yields frames.
pub struct OpcUaSource {
    rt: tokio::runtime::Runtime,
    rx: Receiver<Msg>,
    assembly: Assembly,
    hold: Duration,
    shared: Arc<Shared>,
    stats: Arc<StatsCounters>,
    missing: Arc<std::sync::atomic::AtomicU64>,
    map: Arc<TagMap>,
    endpoint: String,
    stop: StopFlag,
    limiter: super::arm::SetpointLimiter,
}

fn identity(cfg: &OpcUaClientConfig) -> Result<IdentityToken, BridgeError> {
    if let (Some(c), Some(k)) = (&cfg.user_cert, &cfg.user_key) {
        return IdentityToken::new_x509_path(c, k).map_err(|e| ua_err("user certificate", format!("{e:?}")));
    }
    if let Some(u) = &cfg.user {
        let pw = match (&cfg.password_env, &cfg.password) {
            (Some(var), _) => std::env::var(var).map_err(|_| BridgeError::Config {
                path: "[opcua]".into(),
                message: format!("password_env {var} is not set"),
            })?,
            (None, Some(p)) => p.clone(),
            (None, None) => {
                return Err(BridgeError::Config {
                    path: "[opcua]".into(),
                    message: "user without password or password_env".into(),
                });
            }
        };
        return Ok(IdentityToken::new_user_name(u.clone(), pw));
    }
    Ok(IdentityToken::Anonymous)
}

fn token_type(t: &IdentityToken) -> UserTokenType {
    match t {
        IdentityToken::Anonymous => UserTokenType::Anonymous,
        IdentityToken::UserName(..) => UserTokenType::UserName,
        IdentityToken::X509(..) => UserTokenType::Certificate,
        IdentityToken::IssuedToken(..) => UserTokenType::IssuedToken,
    }
}

impl OpcUaSource {
    /// Start the client: it connects (and reconnects) in the background.
    pub fn connect(cfg: OpcUaClientConfig, map: TagMap, stop: StopFlag) -> Result<Self, BridgeError> {
        // Validate before anything can panic inside the library.
        min_mode_rank(&cfg.min_security)?;
        let id = identity(&cfg)?;
        if cfg.publish_interval_ms == 0 || cfg.queue_size == 0 || cfg.retry_initial_ms == 0 {
            return Err(BridgeError::Config {
                path: "[opcua]".into(),
                message: "publish_interval_ms, queue_size and retry_initial_ms must be > 0".into(),
            });
        }
        let rt = tokio::runtime::Builder::new_multi_thread()
            .worker_threads(1)
            .thread_name("crowntwin-opcua")
            .enable_all()
            .build()
            .map_err(|e| BridgeError::io("tokio runtime", e))?;
        let (tx, rx) = std::sync::mpsc::sync_channel(8192);
        let shared = Arc::new(Shared {
            session: Mutex::new(None),
            error: Mutex::new(None),
            chosen: Mutex::new(None),
        });
        let stats = Arc::new(StatsCounters::default());
        let missing = Arc::new(std::sync::atomic::AtomicU64::new(0));
        let map = Arc::new(map);
        let endpoint = cfg.endpoint.clone();
        // Hold the newest scan this long for stragglers of the same timestamp.
        let hold = Duration::from_millis(cfg.publish_interval_ms.saturating_mul(2).saturating_add(20));
        let task = ClientTask {
            cfg,
            id,
            map: map.clone(),
            tx,
            shared: shared.clone(),
            stats: stats.clone(),
            missing: missing.clone(),
            stop: stop.clone(),
        };
        rt.spawn(async move {
            let shared = task.shared.clone();
            if let Err(e) = task.run().await
                && let Ok(mut g) = shared.error.lock()
            {
                *g = Some(e.to_string());
            }
        });
        Ok(OpcUaSource {
            rt,
            rx,
            assembly: Assembly::new(map.clone()),
            hold,
            shared,
            stats,
            missing,
            map,
            endpoint,
            stop,
            limiter: super::arm::SetpointLimiter::new(),
        })
    }

    /// The next frame with its timing; `None` when stopped.
    pub fn next_timed(&mut self) -> Result<Option<TimedFrame>, BridgeError> {
        loop {
            if self.stop.is_stopped() {
                return Ok(None);
            }
            if let Some(f) = self.next_timed_for(Duration::from_millis(50))? {
                return Ok(Some(f));
            }
        }
    }

    /// Like [`OpcUaSource::next_timed`] but gives up after `wait` (returns `Ok(None)`).
    pub fn next_timed_for(&mut self, wait: Duration) -> Result<Option<TimedFrame>, BridgeError> {
        let deadline = std::time::Instant::now() + wait;
        loop {
            if self.stop.is_stopped() {
                return Ok(None);
            }
            let now = std::time::Instant::now();
            if now >= deadline {
                return Ok(None);
            }
            // With a scan pending, wait at most `hold` for a newer one.
            let step = if self.assembly.pending.is_some() {
                (deadline - now).min(self.hold)
            } else {
                deadline - now
            };
            let out = match self.rx.recv_timeout(step) {
                Ok(m) => self.assembly.feed(m, &self.stats),
                Err(RecvTimeoutError::Timeout) => self.assembly.take_pending(),
                // Stopped while waiting: the client task ended because it was told to. A scan
                // still being assembled comes out; the next call sees the stop.
                Err(RecvTimeoutError::Disconnected) if self.stop.is_stopped() => self.assembly.take_pending(),
                Err(RecvTimeoutError::Disconnected) => {
                    return Err(BridgeError::OpcUa(
                        self.last_error().unwrap_or_else(|| "client task ended".into()),
                    ));
                }
            };
            if let Some(tf) = out {
                StatsCounters::bump(&self.stats.delivered);
                if self.map.time.is_some() || self.map.frame.is_some() {
                    let off = self.assembly.offset.update(tf.frame.t_s, tf.rx_unix_ns as f64 * 1e-9);
                    self.stats
                        .clock_offset_us
                        .store((off * 1e6) as i64 as u64, std::sync::atomic::Ordering::Relaxed);
                }
                return Ok(Some(tf));
            }
        }
    }

    /// Whether a session is currently established.
    pub fn connected(&self) -> bool {
        self.shared.session.lock().map(|s| s.is_some()).unwrap_or(false)
    }

    /// Write values to nodes (used by [`super::arm::ArmGuard`]; not guarded here).
    pub fn write_raw(&self, writes: &[(NodeRef, Variant)]) -> Result<(), BridgeError> {
        let session = self
            .shared
            .session
            .lock()
            .ok()
            .and_then(|s| s.clone())
            .ok_or_else(|| BridgeError::OpcUa("not connected".into()))?;
        let mut wv = Vec::new();
        for (n, v) in writes {
            wv.push(WriteValue {
                node_id: node_id(n)?,
                attribute_id: AttributeId::Value as u32,
                index_range: Default::default(),
                value: DataValue::new_now(v.clone()),
            });
        }
        let res = self
            .rt
            .block_on(async { tokio::time::timeout(Duration::from_secs(5), session.write(&wv)).await })
            .map_err(|_| BridgeError::OpcUa("write timed out".into()))?
            .map_err(|e| ua_err("write", format!("{e:?}")))?;
        for (s, (n, _)) in res.iter().zip(writes) {
            if !s.is_good() {
                return Err(BridgeError::OpcUa(format!("write {n}: {s}")));
            }
        }
        Ok(())
    }

    /// The endpoint security in use, `"<policy uri>:<mode>"`, once connected.
    pub fn security(&self) -> Option<String> {
        self.shared.chosen.lock().ok().and_then(|c| c.clone())
    }

    /// The last connection error, if the client is not connected.
    pub fn last_error(&self) -> Option<String> {
        self.shared.error.lock().ok().and_then(|c| c.clone())
    }

    /// The tag map in use.
    pub fn tag_map(&self) -> &TagMap {
        &self.map
    }
}

impl super::arm::RigWriter for OpcUaSource {
    /// Rate-, slew- and range-limited ([`super::arm::SetpointLimiter`]) here, where the write
    /// leaves, and written in the tag map's unit and scale (`[setpoint]`).
    fn write_setpoint(&mut self, torque_nm: f64) -> Result<(), BridgeError> {
        let n = self
            .map
            .setpoint
            .clone()
            .ok_or_else(|| BridgeError::Refused("tag map has no [setpoint] node".into()))?;
        self.limiter.admit(torque_nm, std::time::Instant::now())?;
        let raw = self.map.setpoint_scaling.invert(torque_nm);
        if !raw.is_finite() {
            return Err(BridgeError::Refused(format!(
                "setpoint {torque_nm} Nm has no finite raw value"
            )));
        }
        self.write_raw(&[(n, Variant::Double(raw))])
    }
    fn write_mode(&mut self, mode: Mode) -> Result<(), BridgeError> {
        let n = self
            .map
            .mode_write
            .clone()
            .ok_or_else(|| BridgeError::Refused("tag map has no [mode] write_node".into()))?;
        self.write_raw(&[(n, Variant::Byte(mode as u8))])
    }
}

impl FrameSource for OpcUaSource {
    fn next(&mut self) -> Result<Option<Frame>, BridgeError> {
        Ok(self.next_timed()?.map(|t| t.frame))
    }
    fn stats(&self) -> BridgeStats {
        let mut s = self.stats.snapshot();
        s.missing = self.missing.load(std::sync::atomic::Ordering::Relaxed);
        s
    }
    fn describe(&self) -> String {
        format!("opc ua {}", self.endpoint)
    }
    fn is_live(&self) -> bool {
        true
    }
    fn problem(&self) -> Option<String> {
        if self.connected() {
            None
        } else {
            Some(self.last_error().unwrap_or_else(|| "not connected yet".into()))
        }
    }
    fn as_writer(&mut self) -> Option<&mut dyn super::arm::RigWriter> {
        Some(self)
    }
    fn next_within(&mut self, wait: Duration) -> Result<super::Pull, BridgeError> {
        Ok(match self.next_timed_for(wait)? {
            Some(t) => super::Pull::Frame(t.frame),
            None if self.stop.is_stopped() => super::Pull::End,
            None => super::Pull::Quiet,
        })
    }
}

struct ClientTask {
    cfg: OpcUaClientConfig,
    id: IdentityToken,
    map: Arc<TagMap>,
    tx: SyncSender<Msg>,
    shared: Arc<Shared>,
    stats: Arc<StatsCounters>,
    missing: Arc<std::sync::atomic::AtomicU64>,
    stop: StopFlag,
}

impl ClientTask {
    async fn run(self) -> Result<(), BridgeError> {
        let mut delay = Duration::from_millis(self.cfg.retry_initial_ms);
        let max = Duration::from_millis(self.cfg.retry_max_ms.max(self.cfg.retry_initial_ms));
        let mut sessions = 0u64;
        while !self.stop.is_stopped() {
            match self.session_once(&mut sessions).await {
                Ok(()) => delay = Duration::from_millis(self.cfg.retry_initial_ms),
                Err(e @ BridgeError::Config { .. }) => return Err(e),
                Err(e) => {
                    if let Ok(mut g) = self.shared.error.lock() {
                        *g = Some(e.to_string());
                    }
                }
            }
            if let Ok(mut s) = self.shared.session.lock() {
                *s = None;
            }
            if self.stop.is_stopped() {
                break;
            }
            tokio::time::sleep(delay).await;
            delay = delay.saturating_mul(2).min(max);
        }
        Ok(())
    }

    /// One session: connect, subscribe, run until the session loop ends or stop.
    async fn session_once(&self, sessions: &mut u64) -> Result<(), BridgeError> {
        let cfg = &self.cfg;
        let mut client = ClientBuilder::new()
            .application_name("crowntwin bridge")
            .application_uri("urn:crowntwin:bridge")
            .product_uri("urn:crowntwin")
            .pki_dir(cfg.pki_dir.clone())
            .create_sample_keypair(cfg.create_keypair)
            .trust_server_certs(cfg.trust_server_certs)
            // One reconnect policy, ours (see the module docs): the library's session loop ends
            // when the connection is lost, and `run` backs off and builds a fresh session.
            .session_retry_limit(0)
            .keep_alive_interval(Duration::from_millis(500))
            .session_timeout(10_000)
            .client()
            .map_err(|e| BridgeError::Config {
                path: "[opcua]".into(),
                message: e.join("; "),
            })?;
        let endpoints = tokio::time::timeout(
            Duration::from_secs(5),
            client.get_server_endpoints_from_url(cfg.endpoint.as_str()),
        )
        .await
        .map_err(|_| BridgeError::OpcUa(format!("{}: get endpoints timed out", cfg.endpoint)))?
        .map_err(|e| ua_err(&format!("get endpoints {}", cfg.endpoint), format!("{e:?}")))?;
        let mut ep = choose_endpoint(&endpoints, &cfg.security, &cfg.min_security, token_type(&self.id))?;
        // The server may advertise a host name we cannot reach; keep the URL we were given
        // (and so stay on loopback when we were told loopback).
        ep.endpoint_url = cfg.endpoint.as_str().into();
        if let Ok(mut c) = self.shared.chosen.lock() {
            *c = Some(format!("{}:{:?}", ep.security_policy_uri, ep.security_mode));
        }
        let (session, event_loop) = client
            .connect_to_endpoint_directly(ep, self.id.clone())
            .map_err(|e| ua_err("connect", format!("{e:?}")))?;
        let stop = self.stop.clone();
        let stats = self.stats.clone();
        let loop_task = tokio::spawn(async move {
            use futures::StreamExt;
            let stream = event_loop.enter();
            futures::pin_mut!(stream);
            while let Some(r) = stream.next().await {
                if stop.is_stopped() {
                    break;
                }
                match r {
                    Ok(opcua::client::SessionPollResult::ConnectionLost(_))
                    | Ok(opcua::client::SessionPollResult::ReconnectFailed(_))
                    | Ok(opcua::client::SessionPollResult::FinishedDisconnect) => {
                        StatsCounters::bump(&stats.peer_timeouts);
                        break;
                    }
                    Ok(_) => {}
                    Err(_) => break,
                }
            }
        });
        let connected = tokio::time::timeout(Duration::from_secs(10), session.wait_for_connection())
            .await
            .unwrap_or(false);
        if !connected {
            loop_task.abort();
            return Err(BridgeError::OpcUa(format!("{}: could not connect", cfg.endpoint)));
        }
        if *sessions > 0 {
            StatsCounters::bump(&self.stats.reconnects);
        }
        *sessions += 1;
        if let Ok(mut s) = self.shared.session.lock() {
            *s = Some(session.clone());
        }
        if let Ok(mut g) = self.shared.error.lock() {
            *g = None;
        }
        let res = self.subscribe(&session).await;
        if let Err(e) = res {
            let _ = session.disconnect().await;
            loop_task.abort();
            return Err(e);
        }
        // Run until stopped or the session loop ends (gave up reconnecting).
        let mut loop_task = loop_task;
        loop {
            if self.stop.is_stopped() {
                let _ = tokio::time::timeout(Duration::from_secs(2), session.disconnect()).await;
                loop_task.abort();
                return Ok(());
            }
            match tokio::time::timeout(Duration::from_millis(100), &mut loop_task).await {
                Ok(_) => {
                    return Err(BridgeError::OpcUa("session loop ended".into()));
                }
                Err(_) => continue,
            }
        }
    }

    async fn subscribe(&self, session: &Arc<Session>) -> Result<(), BridgeError> {
        let map = &self.map;
        let mut roles = HashMap::new();
        if let Some(n) = &map.frame {
            roles.insert(node_id(n)?, Role::FrameArray);
        } else {
            for c in &map.channels {
                roles.insert(node_id(&c.node)?, Role::Channel(c.channel));
            }
            if let Some(n) = &map.time {
                roles.insert(node_id(n)?, Role::Time);
            }
            if let Some(n) = &map.mode {
                roles.insert(node_id(n)?, Role::Mode);
            }
            if let Some(n) = &map.alarms {
                roles.insert(node_id(n)?, Role::Alarms);
            }
        }
        // The consumer forgets the old session's state before the new initial values.
        if self.tx.try_send(Msg::NewSubscription).is_err() {
            self.missing.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        }
        let asm = Notifier {
            roles: roles.clone(),
            tx: self.tx.clone(),
            stats: self.stats.clone(),
            missing: self.missing.clone(),
        };
        let sub = session
            .create_subscription(
                Duration::from_millis(self.cfg.publish_interval_ms),
                60,
                10,
                0,
                0,
                true,
                asm,
            )
            .await
            .map_err(|e| ua_err("create subscription", format!("{e:?}")))?;
        let mut items: Vec<(NodeId, Role)> = roles.into_iter().collect();
        items.sort_by_key(|(_, r)| format!("{r:?}"));
        let reqs: Vec<MonitoredItemCreateRequest> = items
            .iter()
            .map(|(id, _)| MonitoredItemCreateRequest {
                item_to_monitor: ReadValueId {
                    node_id: id.clone(),
                    attribute_id: AttributeId::Value as u32,
                    ..Default::default()
                },
                monitoring_mode: MonitoringMode::Reporting,
                requested_parameters: MonitoringParameters {
                    sampling_interval: self.cfg.sampling_interval_ms,
                    queue_size: self.cfg.queue_size,
                    discard_oldest: true,
                    ..Default::default()
                },
            })
            .collect();
        let res = session
            .create_monitored_items(sub, TimestampsToReturn::Both, reqs)
            .await
            .map_err(|e| ua_err("create monitored items", format!("{e:?}")))?;
        for (r, (id, _)) in res.iter().zip(&items) {
            if !r.result.status_code.is_good() {
                return Err(BridgeError::OpcUa(format!("monitor {id}: {}", r.result.status_code)));
            }
        }
        Ok(())
    }
}

/// Create a self-signed X.509 user certificate (DER) and its private key (PEM), for
/// `user_cert`/`user_key` of a client and `x509_users` of the simulator.
pub fn create_user_certificate(
    common_name: &str,
    cert_path: &std::path::Path,
    key_path: &std::path::Path,
) -> Result<(), BridgeError> {
    let data = opcua::crypto::X509Data {
        key_size: 2048,
        common_name: common_name.into(),
        organization: "crowntwin".into(),
        organizational_unit: "rig operators".into(),
        country: "NO".into(),
        state: "Agder".into(),
        alt_host_names: vec![format!("urn:crowntwin:user:{common_name}")].into(),
        certificate_duration_days: 365,
    };
    opcua::crypto::CertificateStore::create_certificate_and_key(&data, true, cert_path, key_path)
        .map(|_| ())
        .map_err(|e| ua_err("create user certificate", e))
}

/// Raw values the rig simulator received from clients (for the arming tests), the latest
/// [`MAX_WRITE_LOG`] of each kind; the totals count every accepted write.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ReceivedWrites {
    /// Torque setpoints written [Nm], in order.
    pub setpoints: Vec<f64>,
    /// Modes written, in order.
    pub modes: Vec<u8>,
    /// Setpoint writes accepted in all.
    pub setpoints_total: u64,
    /// Mode writes accepted in all.
    pub modes_total: u64,
}

/// Writes of each kind the simulator remembers (older ones are dropped, in halves).
pub const MAX_WRITE_LOG: usize = 10_000;

impl ReceivedWrites {
    fn push_setpoint(&mut self, x: f64) {
        if self.setpoints.len() >= MAX_WRITE_LOG {
            self.setpoints.drain(..MAX_WRITE_LOG / 2);
        }
        self.setpoints.push(x);
        self.setpoints_total = self.setpoints_total.saturating_add(1);
    }
    fn push_mode(&mut self, m: u8) {
        if self.modes.len() >= MAX_WRITE_LOG {
            self.modes.drain(..MAX_WRITE_LOG / 2);
        }
        self.modes.push(m);
        self.modes_total = self.modes_total.saturating_add(1);
    }
}

/// The rig simulator's authenticator: logins as the default authenticator checks them (the
/// endpoints say which identities each accepts), and the command nodes are writable only for
/// the users with `role = "write"` — read-only for anonymous and read users.
struct RigSimAuth {
    inner: opcua::server::authenticator::DefaultAuthenticator,
    writers: std::collections::BTreeSet<String>,
}

#[async_trait::async_trait]
impl opcua::server::authenticator::AuthManager for RigSimAuth {
    async fn authenticate_anonymous_token(
        &self,
        endpoint: &opcua::server::ServerEndpoint,
    ) -> Result<(), opcua::types::Error> {
        self.inner.authenticate_anonymous_token(endpoint).await
    }

    async fn authenticate_username_identity_token(
        &self,
        endpoint: &opcua::server::ServerEndpoint,
        username: &str,
        password: &opcua::server::authenticator::Password,
    ) -> Result<opcua::server::authenticator::UserToken, opcua::types::Error> {
        self.inner
            .authenticate_username_identity_token(endpoint, username, password)
            .await
    }

    async fn authenticate_x509_identity_token(
        &self,
        endpoint: &opcua::server::ServerEndpoint,
        signing_thumbprint: &opcua::crypto::Thumbprint,
    ) -> Result<opcua::server::authenticator::UserToken, opcua::types::Error> {
        self.inner
            .authenticate_x509_identity_token(endpoint, signing_thumbprint)
            .await
    }

    fn effective_user_access_level(
        &self,
        token: &opcua::server::authenticator::UserToken,
        user_access_level: AccessLevel,
        _node_id: &NodeId,
    ) -> AccessLevel {
        let mut l = user_access_level;
        if !self.writers.contains(&token.0) {
            l.remove(AccessLevel::CURRENT_WRITE);
        }
        l
    }

    fn user_token_policies(&self, endpoint: &opcua::server::ServerEndpoint) -> Vec<opcua::types::UserTokenPolicy> {
        self.inner.user_token_policies(endpoint)
    }

    fn core_permissions(
        &self,
        token: &opcua::server::authenticator::UserToken,
    ) -> opcua::server::authenticator::CoreServerPermissions {
        self.inner.core_permissions(token)
    }
}

/// The rig simulator's OPC UA server: serves frames on the default tag map
/// ([`TagMap::default_for_namespace`]) plus the atomic `Rig.frame` array.
pub struct OpcUaRigServer {
    handle: ServerHandle,
    nm: Arc<InMemoryNodeManager<SimpleNodeManagerImpl>>,
    map: TagMap,
    frame_node: NodeId,
    ids: Vec<NodeId>,
    addr: SocketAddr,
    namespace: u16,
    writes: Arc<Mutex<ReceivedWrites>>,
}

fn offered_policies(names: &[String]) -> Result<Vec<(String, SecurityPolicy, MessageSecurityMode)>, BridgeError> {
    let mut out = Vec::new();
    for n in names {
        let p = match n.to_ascii_lowercase().as_str() {
            "none" => {
                out.push(("none".into(), SecurityPolicy::None, MessageSecurityMode::None));
                continue;
            }
            "basic256sha256" => SecurityPolicy::Basic256Sha256,
            "aes128sha256rsaoaep" => SecurityPolicy::Aes128Sha256RsaOaep,
            "aes256sha256rsapss" => SecurityPolicy::Aes256Sha256RsaPss,
            other => {
                return Err(BridgeError::Config {
                    path: "[opcua]".into(),
                    message: format!("security {other:?} is not offered by the simulator"),
                });
            }
        };
        out.push((format!("{n}_sign"), p, MessageSecurityMode::Sign));
        out.push((format!("{n}_sign_encrypt"), p, MessageSecurityMode::SignAndEncrypt));
    }
    if out.is_empty() {
        return Err(BridgeError::Config {
            path: "[opcua]".into(),
            message: "security: offer at least one policy".into(),
        });
    }
    Ok(out)
}

impl OpcUaRigServer {
    /// Bind and start the server on the current tokio runtime.
    pub async fn start(cfg: &OpcUaServerConfig) -> Result<Self, BridgeError> {
        let listener = tokio::net::TcpListener::bind(&cfg.bind)
            .await
            .map_err(|e| BridgeError::io(format!("bind opc ua {}", cfg.bind), e))?;
        let addr = listener
            .local_addr()
            .map_err(|e| BridgeError::io("opc ua local_addr", e))?;
        let host = addr.ip().to_string();
        // Who may log in where: anonymous (read-only) on every endpoint; users only on Sign
        // or SignAndEncrypt endpoints, so a password never crosses an unsigned channel and a
        // write always comes over a signed one. Who may write: RigSimAuth.
        let mut user_ids: Vec<String> = Vec::new();
        let mut tokens: BTreeMap<String, ServerUserToken> = BTreeMap::new();
        let mut writers = std::collections::BTreeSet::new();
        for (i, u) in cfg.users.iter().enumerate() {
            let password = match &u.password_env {
                Some(var) => match std::env::var(var) {
                    Ok(p) => p,
                    Err(_) => {
                        eprintln!("rig-sim: user {:?} not offered: {var} is not set", u.user);
                        continue;
                    }
                },
                None => u.password.clone(),
            };
            if password.is_empty() {
                return Err(BridgeError::Config {
                    path: "[opcua]".into(),
                    message: format!("user {:?} has an empty password", u.user),
                });
            }
            let id = format!("user{i}");
            tokens.insert(
                id.clone(),
                ServerUserToken::user_pass(u.user.as_str(), password.as_str()),
            );
            if u.role == super::config::UserRole::Write {
                writers.insert(id.clone());
            }
            user_ids.push(id);
        }
        for (i, u) in cfg.x509_users.iter().enumerate() {
            let id = format!("x509_{i}");
            let mut t = ServerUserToken::x509(u.user.as_str(), &u.cert);
            t.read_thumbprint();
            tokens.insert(id.clone(), t);
            if u.role == super::config::UserRole::Write {
                writers.insert(id.clone());
            }
            user_ids.push(id);
        }
        let mut b = ServerBuilder::new()
            .application_name("crowntwin rig simulator")
            .application_uri("urn:crowntwin:rig-sim")
            .product_uri("urn:crowntwin")
            .create_sample_keypair(true)
            .pki_dir(cfg.pki_dir.clone())
            .trust_client_certs(cfg.trust_client_certs)
            .host(host.clone())
            .port(addr.port())
            .discovery_urls(vec![format!("opc.tcp://{host}:{}/", addr.port())])
            .subscription_poll_interval_ms(cfg.min_publish_interval_ms.max(1))
            .diagnostics_enabled(false)
            .with_authenticator(Arc::new(RigSimAuth {
                inner: opcua::server::authenticator::DefaultAuthenticator::new(tokens.clone()),
                writers,
            }))
            .with_node_manager(simple_node_manager(
                NamespaceMetadata {
                    namespace_uri: cfg.namespace_uri.clone(),
                    ..Default::default()
                },
                "crowntwin",
            ));
        for (id, t) in tokens {
            b = b.add_user_token(&id, t);
        }
        let mut offered = 0;
        for (name, p, m) in offered_policies(&cfg.security)? {
            let mut ids: Vec<&str> = Vec::new();
            if cfg.anonymous {
                ids.push(ANONYMOUS_USER_TOKEN_ID);
            }
            if m != MessageSecurityMode::None {
                ids.extend(user_ids.iter().map(String::as_str));
            }
            if ids.is_empty() {
                continue;
            }
            b = b.add_endpoint(name, ("/", p, m, &ids as &[&str]));
            offered += 1;
        }
        if offered == 0 {
            return Err(BridgeError::Config {
                path: "[opcua]".into(),
                message: "no identity offered: enable anonymous, or add users and a secure policy (users never log in over security none)".into(),
            });
        }
        {
            let l = b.limits_mut();
            l.subscriptions.min_publishing_interval_ms = cfg.min_publish_interval_ms.max(1) as f64;
            l.subscriptions.min_sampling_interval_ms = 0.0;
            l.subscriptions.max_monitored_item_queue_size = cfg.max_queue_size.max(1);
            l.subscriptions.max_queued_notifications = 1000;
        }
        let (server, handle) = b.build().map_err(|e| ua_err("build server", e))?;
        let nm = handle
            .node_managers()
            .get_of_type::<SimpleNodeManager>()
            .ok_or_else(|| BridgeError::OpcUa("simple node manager missing".into()))?;
        let ns = handle
            .get_namespace_index(&cfg.namespace_uri)
            .ok_or_else(|| BridgeError::OpcUa("namespace not registered".into()))?;
        let map = TagMap::default_for_namespace(ns);
        let writes = Arc::new(Mutex::new(ReceivedWrites::default()));
        let folder = NodeId::new(ns, "Rig");
        let frame_node = NodeId::new(ns, "Rig.frame");
        let mut ids = Vec::new();
        {
            let mut space = nm.address_space().write();
            space.add_folder(&folder, "Rig", "Rig", &ObjectId::ObjectsFolder.into());
            let mut vars = Vec::new();
            let ro = AccessLevel::CURRENT_READ;
            let rw = AccessLevel::CURRENT_READ | AccessLevel::CURRENT_WRITE;
            let mut add = |id: &NodeId, name: &str, v: Variant, ty: DataTypeId, al: AccessLevel| {
                vars.push(
                    VariableBuilder::new(id, name, name)
                        .value(v)
                        .data_type(ty)
                        .access_level(al)
                        .user_access_level(al)
                        .build(),
                );
            };
            for c in &map.channels {
                let id = node_id(&c.node)?;
                add(&id, CHANNELS[c.channel].0, Variant::Double(0.0), DataTypeId::Double, ro);
                ids.push(id);
            }
            let t = NodeId::new(ns, "Rig.t_s");
            add(&t, "t_s", Variant::Double(0.0), DataTypeId::Double, ro);
            add(
                &NodeId::new(ns, "Rig.mode"),
                "mode",
                Variant::Byte(0),
                DataTypeId::Byte,
                ro,
            );
            add(
                &NodeId::new(ns, "Rig.alarms"),
                "alarms",
                Variant::UInt32(0),
                DataTypeId::UInt32,
                ro,
            );
            add(
                &NodeId::new(ns, "Rig.torque_sp_cmd"),
                "torque_sp_cmd",
                Variant::Double(0.0),
                DataTypeId::Double,
                rw,
            );
            add(
                &NodeId::new(ns, "Rig.mode_cmd"),
                "mode_cmd",
                Variant::Byte(0),
                DataTypeId::Byte,
                rw,
            );
            add(
                &frame_node,
                "frame",
                Variant::from(vec![0.0f64; FRAME_ARRAY_LEN]),
                DataTypeId::Double,
                ro,
            );
            let _ = space.add_variables(vars, &folder);
        }
        {
            let w = writes.clone();
            nm.inner()
                .add_write_callback(NodeId::new(ns, "Rig.torque_sp_cmd"), move |dv, _| {
                    match dv.value.as_ref().and_then(variant_f64) {
                        Some(x) if x.is_finite() && x.abs() <= super::arm::MAX_TORQUE_SP_NM => {
                            if let Ok(mut g) = w.lock() {
                                g.push_setpoint(x);
                            }
                            StatusCode::Good
                        }
                        Some(_) => StatusCode::BadOutOfRange,
                        None => StatusCode::BadTypeMismatch,
                    }
                });
            let w = writes.clone();
            nm.inner()
                .add_write_callback(NodeId::new(ns, "Rig.mode_cmd"), move |dv, _| {
                    match dv.value.as_ref().and_then(variant_f64) {
                        Some(x) if (0.0..=3.0).contains(&x) && x.fract() == 0.0 => {
                            if let Ok(mut g) = w.lock() {
                                g.push_mode(x as u8);
                            }
                            StatusCode::Good
                        }
                        _ => StatusCode::BadOutOfRange,
                    }
                });
        }
        tokio::spawn(server.run_with(listener));
        Ok(OpcUaRigServer {
            handle,
            nm,
            map,
            frame_node,
            ids,
            addr,
            namespace: ns,
            writes,
        })
    }

    /// The bound address.
    pub fn local_addr(&self) -> SocketAddr {
        self.addr
    }

    /// The endpoint URL to give clients.
    pub fn endpoint_url(&self) -> String {
        format!("opc.tcp://{}:{}/", self.addr.ip(), self.addr.port())
    }

    /// Namespace index of the rig nodes.
    pub fn namespace(&self) -> u16 {
        self.namespace
    }

    /// The tag map this server serves.
    pub fn tag_map(&self) -> &TagMap {
        &self.map
    }

    /// What clients wrote.
    pub fn writes(&self) -> ReceivedWrites {
        self.writes.lock().map(|g| g.clone()).unwrap_or_default()
    }

    /// Publish one frame: all tags get the same source timestamp (one PLC scan).
    pub fn publish(&self, f: &Frame) -> Result<(), BridgeError> {
        let now = DateTime::now();
        let dv = |v: Variant| DataValue {
            value: Some(v),
            status: Some(StatusCode::Good),
            source_timestamp: Some(now),
            source_picoseconds: None,
            server_timestamp: Some(now),
            server_picoseconds: None,
        };
        let ns = self.namespace;
        let t = NodeId::new(ns, "Rig.t_s");
        let m = NodeId::new(ns, "Rig.mode");
        let a = NodeId::new(ns, "Rig.alarms");
        let mut arr = Vec::with_capacity(FRAME_ARRAY_LEN);
        arr.push(f.t_s);
        arr.extend_from_slice(&f.values);
        arr.push(f.mode as u8 as f64);
        arr.push(f.alarms as f64);
        let mut updates: Vec<(&NodeId, Option<&opcua::types::NumericRange>, DataValue)> = self
            .ids
            .iter()
            .zip(&self.map.channels)
            .map(|(id, c)| (id, None, dv(Variant::Double(c.invert(f.values[c.channel])))))
            .collect();
        updates.push((&t, None, dv(Variant::Double(f.t_s))));
        updates.push((&m, None, dv(Variant::Byte(f.mode as u8))));
        updates.push((&a, None, dv(Variant::UInt32(f.alarms))));
        updates.push((&self.frame_node, None, dv(Variant::from(arr))));
        self.nm
            .set_values(self.handle.subscriptions(), updates.into_iter())
            .map_err(|s| BridgeError::OpcUa(format!("set values: {s}")))
    }

    /// Stop the server (clients see the connection drop).
    pub fn shutdown(&self) {
        self.handle.cancel();
    }
}

impl Drop for OpcUaRigServer {
    fn drop(&mut self) {
        self.handle.cancel();
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use opcua::types::UserTokenPolicy;

    fn ep(p: SecurityPolicy, m: MessageSecurityMode, level: u8, t: UserTokenType) -> EndpointDescription {
        EndpointDescription {
            endpoint_url: "opc.tcp://127.0.0.1:4840/".into(),
            security_policy_uri: p.to_uri().into(),
            security_mode: m,
            security_level: level,
            user_identity_tokens: Some(vec![UserTokenPolicy {
                token_type: t,
                ..Default::default()
            }]),
            ..Default::default()
        }
    }

    #[test]
    fn strongest_endpoint_wins_and_weak_ones_are_refused() {
        use MessageSecurityMode as M;
        use SecurityPolicy as P;
        use UserTokenType as T;
        let eps = vec![
            ep(P::None, M::None, 0, T::Anonymous),
            ep(P::Basic256Sha256, M::SignAndEncrypt, 9, T::UserName),
            ep(P::Aes256Sha256RsaPss, M::Sign, 200, T::UserName),
            ep(P::Aes256Sha256RsaPss, M::SignAndEncrypt, 1, T::UserName),
            ep(P::Basic128Rsa15, M::SignAndEncrypt, 255, T::UserName),
        ];
        let best = |sec: &str, min: &str, t| choose_endpoint(&eps, sec, min, t);
        let e = best("best", "none", T::UserName).expect("best");
        assert_eq!(
            SecurityPolicy::from_uri(e.security_policy_uri.as_ref()),
            P::Aes256Sha256RsaPss
        );
        assert_eq!(e.security_mode, M::SignAndEncrypt);
        // Anonymous is only offered without security; a minimum of Sign refuses it.
        assert!(best("best", "none", T::Anonymous).is_ok());
        assert!(best("best", "sign", T::Anonymous).is_err());
        // An explicit choice.
        let e = best("Basic256Sha256:SignAndEncrypt", "none", T::UserName).expect("explicit");
        assert_eq!(
            SecurityPolicy::from_uri(e.security_policy_uri.as_ref()),
            P::Basic256Sha256
        );
        assert!(best("Nope:Sign", "none", T::UserName).is_err());
        assert!(best("best", "bogus", T::UserName).is_err());
    }

    #[test]
    fn datetime_converts_to_unix_ns() {
        let d = DateTime::ymd_hms(1970, 1, 1, 0, 0, 1);
        assert_eq!(datetime_to_unix_ns(&d), 1_000_000_000);
    }
}
