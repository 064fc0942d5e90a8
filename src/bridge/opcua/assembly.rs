//! Frames put together from the subscription's notifications: the callback sorts each
//! notification into groups of one source timestamp ([`Notifier`], on the tokio thread); the
//! consumer holds the newest group until a newer timestamp or the hold time, sample and hold,
//! and emits nothing until every subscribed tag has reported ([`Assembly`]).

use std::collections::{BTreeMap, HashMap};
use std::sync::Arc;
use std::sync::mpsc::{SyncSender, TrySendError};

use opcua::client::{MonitoredItemMap, OnSubscriptionNotificationCore};
use opcua::types::{DataChangeNotification, DataValue, NodeId, NotificationMessage};

use super::{FRAME_ARRAY_LEN, TimedFrame, Variant, datetime_to_unix_ns, variant_f64};
use crate::bridge::clock::{ClockOffsetEstimator, unix_now_ns};
use crate::bridge::tagmap::TagMap;
use crate::bridge::{Frame, Mode, N_CHANNELS, StatsCounters};

#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) enum Role {
    Channel(usize),
    Time,
    Mode,
    Alarms,
    FrameArray,
}

/// What the subscription callback hands to the consumer thread.
pub(super) enum Msg {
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
pub(super) struct Notifier {
    pub(super) roles: HashMap<NodeId, Role>,
    pub(super) tx: SyncSender<Msg>,
    pub(super) stats: Arc<StatsCounters>,
    pub(super) missing: Arc<std::sync::atomic::AtomicU64>,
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
pub(super) struct Assembly {
    map: Arc<TagMap>,
    n_roles: usize,
    seen: Vec<Role>,
    current: Frame,
    /// (source ts, receive time) of the group being collected.
    pub(super) pending: Option<(i64, i64)>,
    last_emitted: i64,
    pub(super) offset: ClockOffsetEstimator,
}

impl Assembly {
    pub(super) fn new(map: Arc<TagMap>) -> Self {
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
    pub(super) fn take_pending(&mut self) -> Option<TimedFrame> {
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
    pub(super) fn feed(&mut self, m: Msg, stats: &StatsCounters) -> Option<TimedFrame> {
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
