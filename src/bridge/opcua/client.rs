//! The OPC UA client source: picks the strongest endpoint it supports for its identity,
//! refuses anything under `min_security`, subscribes to the tag map's nodes on its own tokio
//! runtime and reconnects with exponential backoff (see the module above for the policy).

use std::collections::HashMap;
use std::str::FromStr;
use std::sync::mpsc::{Receiver, RecvTimeoutError, SyncSender};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use opcua::client::{ClientBuilder, IdentityToken, Session};
use opcua::crypto::SecurityPolicy;
use opcua::types::{
    AttributeId, DataValue, EndpointDescription, MessageSecurityMode, MonitoredItemCreateRequest, MonitoringMode,
    MonitoringParameters, NodeId, ReadValueId, TimestampsToReturn, UserTokenType, WriteValue,
};

use super::assembly::{Assembly, Msg, Notifier, Role};
use super::{TimedFrame, Variant, node_id, ua_err};
use crate::bridge::config::OpcUaClientConfig;
use crate::bridge::tagmap::{NodeRef, TagMap};
use crate::bridge::{BridgeError, BridgeStats, Frame, FrameSource, Mode, StatsCounters, StopFlag};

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
    limiter: crate::bridge::arm::SetpointLimiter,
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
            limiter: crate::bridge::arm::SetpointLimiter::new(),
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

    /// Write values to nodes (used by [`crate::bridge::arm::ArmGuard`]; not guarded here).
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

impl crate::bridge::arm::RigWriter for OpcUaSource {
    /// Rate-, slew- and range-limited ([`crate::bridge::arm::SetpointLimiter`]) here, where the write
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
    fn as_writer(&mut self) -> Option<&mut dyn crate::bridge::arm::RigWriter> {
        Some(self)
    }
    fn next_within(&mut self, wait: Duration) -> Result<crate::bridge::Pull, BridgeError> {
        Ok(match self.next_timed_for(wait)? {
            Some(t) => crate::bridge::Pull::Frame(t.frame),
            None if self.stop.is_stopped() => crate::bridge::Pull::End,
            None => crate::bridge::Pull::Quiet,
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
}
