//! The rig simulator's node set: the channel, time, mode, alarm and frame nodes it publishes,
//! and the command nodes clients write, with what they received.

use std::sync::{Arc, Mutex};

use opcua::server::address_space::{AccessLevel, VariableBuilder};
use opcua::server::node_manager::memory::{InMemoryNodeManager, SimpleNodeManagerImpl};
use opcua::types::{DataTypeId, NodeId, ObjectId, StatusCode};

use super::{FRAME_ARRAY_LEN, Variant, node_id, variant_f64};
use crate::bridge::tagmap::TagMap;
use crate::bridge::{BridgeError, CHANNELS};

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

/// Adds the rig's node set to the address space of `nm` in namespace `ns`: under the folder
/// `Rig`, one read-only Double per channel of `map`, `t_s`, `mode` (Byte), `alarms` (UInt32),
/// the atomic `frame` array ([`FRAME_ARRAY_LEN`] Doubles), and the two command nodes
/// `torque_sp_cmd` (Nm, finite and within `arm::MAX_TORQUE_SP_NM`) and `mode_cmd` (0–3), whose
/// accepted writes go to `writes`. Returns the frame node and the channels' nodes (in `map`'s
/// order).
pub(super) fn add_rig_nodes(
    nm: &InMemoryNodeManager<SimpleNodeManagerImpl>,
    ns: u16,
    map: &TagMap,
    writes: &Arc<Mutex<ReceivedWrites>>,
) -> Result<(NodeId, Vec<NodeId>), BridgeError> {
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
                    Some(x) if x.is_finite() && x.abs() <= crate::bridge::arm::MAX_TORQUE_SP_NM => {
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
    Ok((frame_node, ids))
}
