//! RTDE wire types and values (big-endian), the type UR gives each field name, and recipes:
//! the ordered fields of a data package, encoded and decoded with exact sizes.

/// The wire types of RTDE fields.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum WireType {
    Double,
    Vector6d,
    Vector3d,
    Vector6Int32,
    Vector6Uint32,
    Uint64,
    Uint32,
    Int32,
    Uint8,
    Bool,
}

impl WireType {
    pub const ALL: [WireType; 10] = [
        WireType::Double,
        WireType::Vector6d,
        WireType::Vector3d,
        WireType::Vector6Int32,
        WireType::Vector6Uint32,
        WireType::Uint64,
        WireType::Uint32,
        WireType::Int32,
        WireType::Uint8,
        WireType::Bool,
    ];

    /// The name the controller uses in setup replies.
    pub fn name(self) -> &'static str {
        match self {
            WireType::Double => "DOUBLE",
            WireType::Vector6d => "VECTOR6D",
            WireType::Vector3d => "VECTOR3D",
            WireType::Vector6Int32 => "VECTOR6INT32",
            WireType::Vector6Uint32 => "VECTOR6UINT32",
            WireType::Uint64 => "UINT64",
            WireType::Uint32 => "UINT32",
            WireType::Int32 => "INT32",
            WireType::Uint8 => "UINT8",
            WireType::Bool => "BOOL",
        }
    }

    pub fn parse(name: &str) -> Option<WireType> {
        WireType::ALL.into_iter().find(|t| t.name() == name)
    }

    /// Bytes on the wire.
    pub fn size(self) -> usize {
        match self {
            WireType::Double | WireType::Uint64 => 8,
            WireType::Vector6d => 48,
            WireType::Vector3d => 24,
            WireType::Vector6Int32 | WireType::Vector6Uint32 => 24,
            WireType::Uint32 | WireType::Int32 => 4,
            WireType::Uint8 | WireType::Bool => 1,
        }
    }
}

/// The type UR's controller gives a field name, if it knows the name.
pub fn field_type(name: &str) -> Option<WireType> {
    use WireType::*;
    let register = |prefix: &str, range: std::ops::RangeInclusive<u32>| {
        name.strip_prefix(prefix).and_then(|n| n.parse::<u32>().ok()).is_some_and(|n| range.contains(&n))
    };
    Some(match name {
        "timestamp" | "speed_scaling" | "target_speed_fraction" | "speed_slider_fraction" => Double,
        "target_q" | "target_qd" | "target_qdd" | "actual_q" | "actual_qd" | "actual_current"
        | "joint_temperatures" | "actual_TCP_pose" | "target_TCP_pose" | "actual_TCP_speed" | "actual_TCP_force" => {
            Vector6d
        }
        "actual_digital_input_bits" | "actual_digital_output_bits" => Uint64,
        "robot_mode" | "safety_mode" => Int32,
        "runtime_state" | "robot_status_bits" | "safety_status_bits" | "speed_slider_mask" => Uint32,
        "joint_mode" => Vector6Int32,
        "standard_digital_output_mask"
        | "standard_digital_output"
        | "tool_digital_output_mask"
        | "tool_digital_output" => Uint8,
        _ if register("output_int_register_", 0..=47) || register("input_int_register_", 0..=47) => Int32,
        _ if register("output_double_register_", 0..=47) || register("input_double_register_", 0..=47) => Double,
        _ if register("input_bit_register_", 64..=127) || register("output_bit_register_", 64..=127) => Bool,
        _ => return None,
    })
}

/// One field's value.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Value {
    Double(f64),
    Vector6d([f64; 6]),
    Vector3d([f64; 3]),
    Vector6Int32([i32; 6]),
    Vector6Uint32([u32; 6]),
    Uint64(u64),
    Uint32(u32),
    Int32(i32),
    Uint8(u8),
    Bool(bool),
}

impl Value {
    pub fn wire_type(&self) -> WireType {
        match self {
            Value::Double(_) => WireType::Double,
            Value::Vector6d(_) => WireType::Vector6d,
            Value::Vector3d(_) => WireType::Vector3d,
            Value::Vector6Int32(_) => WireType::Vector6Int32,
            Value::Vector6Uint32(_) => WireType::Vector6Uint32,
            Value::Uint64(_) => WireType::Uint64,
            Value::Uint32(_) => WireType::Uint32,
            Value::Int32(_) => WireType::Int32,
            Value::Uint8(_) => WireType::Uint8,
            Value::Bool(_) => WireType::Bool,
        }
    }

    fn encode(&self, out: &mut Vec<u8>) {
        match self {
            Value::Double(v) => out.extend_from_slice(&v.to_be_bytes()),
            Value::Vector6d(v) => v.iter().for_each(|x| out.extend_from_slice(&x.to_be_bytes())),
            Value::Vector3d(v) => v.iter().for_each(|x| out.extend_from_slice(&x.to_be_bytes())),
            Value::Vector6Int32(v) => v.iter().for_each(|x| out.extend_from_slice(&x.to_be_bytes())),
            Value::Vector6Uint32(v) => v.iter().for_each(|x| out.extend_from_slice(&x.to_be_bytes())),
            Value::Uint64(v) => out.extend_from_slice(&v.to_be_bytes()),
            Value::Uint32(v) => out.extend_from_slice(&v.to_be_bytes()),
            Value::Int32(v) => out.extend_from_slice(&v.to_be_bytes()),
            Value::Uint8(v) => out.push(*v),
            Value::Bool(v) => out.push(u8::from(*v)),
        }
    }

    /// Decodes one value of type `t` from exactly `t.size()` bytes.
    fn decode(t: WireType, b: &[u8]) -> Option<Value> {
        let f64_at = |i: usize| b.get(i * 8..i * 8 + 8).and_then(|s| s.try_into().ok()).map(f64::from_be_bytes);
        let i32_at = |i: usize| b.get(i * 4..i * 4 + 4).and_then(|s| s.try_into().ok()).map(i32::from_be_bytes);
        let u32_at = |i: usize| b.get(i * 4..i * 4 + 4).and_then(|s| s.try_into().ok()).map(u32::from_be_bytes);
        Some(match t {
            WireType::Double => Value::Double(f64_at(0)?),
            WireType::Vector6d => Value::Vector6d(std::array::from_fn(|i| f64_at(i).unwrap_or(f64::NAN))),
            WireType::Vector3d => Value::Vector3d(std::array::from_fn(|i| f64_at(i).unwrap_or(f64::NAN))),
            WireType::Vector6Int32 => Value::Vector6Int32(std::array::from_fn(|i| i32_at(i).unwrap_or(0))),
            WireType::Vector6Uint32 => Value::Vector6Uint32(std::array::from_fn(|i| u32_at(i).unwrap_or(0))),
            WireType::Uint64 => Value::Uint64(u64::from_be_bytes(b.get(..8)?.try_into().ok()?)),
            WireType::Uint32 => Value::Uint32(u32_at(0)?),
            WireType::Int32 => Value::Int32(i32_at(0)?),
            WireType::Uint8 => Value::Uint8(*b.first()?),
            WireType::Bool => match b.first()? {
                0 => Value::Bool(false),
                1 => Value::Bool(true),
                _ => return None,
            },
        })
    }
}

/// Why a data package does not match its recipe.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum RecipeError {
    #[error("recipe {recipe}: the data has {got} bytes, the recipe's fields take {want}")]
    Size { recipe: u8, got: usize, want: usize },
    #[error("recipe {recipe}: field `{field}` does not hold a {wire} value")]
    Value { recipe: u8, field: String, wire: &'static str },
    #[error("recipe {recipe}: {got} values given for {want} fields")]
    Count { recipe: u8, got: usize, want: usize },
}

/// The ordered fields of one recipe, as agreed in setup.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Recipe {
    pub id: u8,
    pub fields: Vec<(String, WireType)>,
}

impl Recipe {
    /// The bytes one data package of this recipe holds after its recipe id.
    pub fn size(&self) -> usize {
        self.fields.iter().map(|(_, t)| t.size()).sum()
    }

    /// The payload of a data package: the recipe id, then each value in field order.
    pub fn encode(&self, values: &[Value]) -> Result<Vec<u8>, RecipeError> {
        if values.len() != self.fields.len() {
            return Err(RecipeError::Count { recipe: self.id, got: values.len(), want: self.fields.len() });
        }
        let mut out = Vec::with_capacity(1 + self.size());
        out.push(self.id);
        for ((name, t), v) in self.fields.iter().zip(values) {
            if v.wire_type() != *t {
                return Err(RecipeError::Value { recipe: self.id, field: name.clone(), wire: t.name() });
            }
            v.encode(&mut out);
        }
        Ok(out)
    }

    /// The values of a data package's fields (after its recipe id byte), sizes checked exactly.
    pub fn decode(&self, data: &[u8]) -> Result<Vec<Value>, RecipeError> {
        if data.len() != self.size() {
            return Err(RecipeError::Size { recipe: self.id, got: data.len(), want: self.size() });
        }
        let mut at = 0;
        let mut out = Vec::with_capacity(self.fields.len());
        for (name, t) in &self.fields {
            let bytes = &data[at..at + t.size()];
            at += t.size();
            out.push(Value::decode(*t, bytes).ok_or_else(|| RecipeError::Value {
                recipe: self.id,
                field: name.clone(),
                wire: t.name(),
            })?);
        }
        Ok(out)
    }
}
