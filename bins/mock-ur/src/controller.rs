//! The controller state mock-ur serves over RTDE: the arm's joints, the robot and safety modes,
//! the runtime state and clock, and the RTDE input registers (24..47, bits 64..127) with the
//! client that owns each. Registers 0..23 belong to the fieldbus and are always `IN_USE`.

use std::collections::HashMap;

use copycell_rtde::{Value, WireType, field_type};

use crate::rtde_session::{Controller, InputRefusal};

#[derive(Clone, Debug, PartialEq)]
pub struct ControllerState {
    /// Seconds since the controller started.
    pub timestamp: f64,
    pub q: [f64; 6],
    pub qd: [f64; 6],
    /// RTDE `robot_mode` (7 running).
    pub robot_mode: i32,
    /// RTDE `safety_mode` (1 normal, 3 protective stop).
    pub safety_mode: i32,
    /// RTDE `runtime_state` (2 playing, 1 stopped).
    pub runtime_state: u32,
    pub inputs: HashMap<String, Value>,
    pub outputs: HashMap<String, Value>,
    claimed: Vec<String>,
}

impl ControllerState {
    /// A powered, running arm at `q`, its program stopped.
    pub fn running_at(q: [f64; 6]) -> ControllerState {
        ControllerState {
            timestamp: 0.0,
            q,
            qd: [0.0; 6],
            robot_mode: 7,
            safety_mode: 1,
            runtime_state: 1,
            inputs: HashMap::new(),
            outputs: HashMap::new(),
            claimed: Vec::new(),
        }
    }

    /// Frees the inputs a client held (it disconnected).
    pub fn release_inputs(&mut self, names: &[String]) {
        self.claimed.retain(|c| !names.contains(c));
    }
}

/// A register of the fieldbus range (0..23), never an RTDE client's.
fn fieldbus(name: &str) -> bool {
    ["input_int_register_", "input_double_register_"]
        .iter()
        .filter_map(|p| name.strip_prefix(p))
        .any(|n| n.parse::<u32>().is_ok_and(|n| n < 24))
}

impl Controller for ControllerState {
    fn output(&self, name: &str) -> Option<Value> {
        Some(match name {
            "timestamp" => Value::Double(self.timestamp),
            "actual_q" | "target_q" => Value::Vector6d(self.q),
            "actual_qd" | "target_qd" => Value::Vector6d(self.qd),
            "robot_mode" => Value::Int32(self.robot_mode),
            "safety_mode" => Value::Int32(self.safety_mode),
            "runtime_state" => Value::Uint32(self.runtime_state),
            // Output registers exist from power-on, zero until a program writes them.
            _ if name.starts_with("output_") => {
                return self.outputs.get(name).copied().or_else(|| match field_type(name)? {
                    WireType::Int32 => Some(Value::Int32(0)),
                    WireType::Double => Some(Value::Double(0.0)),
                    WireType::Bool => Some(Value::Bool(false)),
                    _ => None,
                });
            }
            _ => return self.outputs.get(name).copied(),
        })
    }

    fn claim_input(&mut self, name: &str) -> Result<WireType, InputRefusal> {
        let t = field_type(name).filter(|_| name.starts_with("input_")).ok_or(InputRefusal::NotFound)?;
        if fieldbus(name) || self.claimed.iter().any(|c| c == name) {
            return Err(InputRefusal::InUse);
        }
        self.claimed.push(name.to_string());
        Ok(t)
    }

    fn write_input(&mut self, name: &str, value: Value) {
        self.inputs.insert(name.to_string(), value);
    }
}
