//! The rig simulator's OPC UA server: its endpoints and security policies, its identities
//! (anonymous read-only; users only over signed channels; writers by role), and the publishing
//! of one frame per PLC scan with one source timestamp.

use std::collections::BTreeMap;
use std::net::SocketAddr;
use std::sync::{Arc, Mutex};

use opcua::crypto::SecurityPolicy;
use opcua::server::address_space::AccessLevel;
use opcua::server::diagnostics::NamespaceMetadata;
use opcua::server::node_manager::memory::{
    InMemoryNodeManager, SimpleNodeManager, SimpleNodeManagerImpl, simple_node_manager,
};
use opcua::server::{ANONYMOUS_USER_TOKEN_ID, ServerBuilder, ServerHandle, ServerUserToken};
use opcua::types::{DataValue, DateTime, MessageSecurityMode, NodeId, StatusCode};

use super::nodes::{ReceivedWrites, add_rig_nodes};
use super::{FRAME_ARRAY_LEN, Variant, ua_err};
use crate::bridge::config::OpcUaServerConfig;
use crate::bridge::tagmap::TagMap;
use crate::bridge::{BridgeError, Frame};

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
            if u.role == crate::bridge::config::UserRole::Write {
                writers.insert(id.clone());
            }
            user_ids.push(id);
        }
        for (i, u) in cfg.x509_users.iter().enumerate() {
            let id = format!("x509_{i}");
            let mut t = ServerUserToken::x509(u.user.as_str(), &u.cert);
            t.read_thumbprint();
            tokens.insert(id.clone(), t);
            if u.role == crate::bridge::config::UserRole::Write {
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
        let (frame_node, ids) = add_rig_nodes(&nm, ns, &map, &writes)?;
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
