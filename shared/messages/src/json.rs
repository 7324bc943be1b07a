//! The JSON form of the messages, for recordings and tools (`copycell record`, `export`,
//! Foxglove): every field by its Rust name, with a JSON schema per message type.
//!
//! Messages are written into zeroed memory, so an array slot past a message's count is all
//! zero bytes. The JSON form leaves such trailing slots out ([`trimmed`]) and reading it back
//! fills them with zeros again: the round trip is exact, byte for byte.

use serde::Serialize;
use serde::de::DeserializeOwned;

use crate::Message;

/// Serde functions for a fixed-capacity array whose trailing all-zero slots are left out.
pub mod trimmed {
    use bytemuck::{NoUninit, Zeroable};
    use serde::de::{Error, SeqAccess, Visitor};
    use serde::ser::SerializeSeq;
    use serde::{Deserialize, Deserializer, Serialize, Serializer};

    fn is_zero<T: NoUninit>(v: &T) -> bool {
        bytemuck::bytes_of(v).iter().all(|b| *b == 0)
    }

    pub fn serialize<S: Serializer, T: Serialize + NoUninit, const N: usize>(
        slots: &[T; N],
        serializer: S,
    ) -> Result<S::Ok, S::Error> {
        let used = slots.iter().rposition(|v| !is_zero(v)).map_or(0, |last| last + 1);
        let mut seq = serializer.serialize_seq(Some(used))?;
        for v in &slots[..used] {
            seq.serialize_element(v)?;
        }
        seq.end()
    }

    pub fn deserialize<'de, D, T, const N: usize>(deserializer: D) -> Result<[T; N], D::Error>
    where
        D: Deserializer<'de>,
        T: Deserialize<'de> + Zeroable + Copy,
    {
        struct Slots<T, const N: usize>(std::marker::PhantomData<T>);
        impl<'de, T: Deserialize<'de> + Zeroable + Copy, const N: usize> Visitor<'de> for Slots<T, N> {
            type Value = [T; N];
            fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
                write!(f, "a list of at most {N} entries")
            }
            fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<[T; N], A::Error> {
                let mut slots = [T::zeroed(); N];
                let mut k = 0;
                while let Some(v) = seq.next_element()? {
                    let slot = slots.get_mut(k).ok_or_else(|| A::Error::invalid_length(k + 1, &self))?;
                    *slot = v;
                    k += 1;
                }
                Ok(slots)
            }
        }
        deserializer.deserialize_seq(Slots::<T, N>(std::marker::PhantomData))
    }
}

/// A message as JSON text.
pub fn to_json<M: Message>(message: &M) -> Vec<u8> {
    // Messages hold only numbers, arrays and strings: serialising them cannot fail.
    serde_json::to_vec(message).unwrap_or_default()
}

/// A message from its JSON form, on the heap (large messages never sit on the stack twice).
pub fn from_json<M: Message>(json: &[u8]) -> Result<Box<M>, serde_json::Error> {
    serde_json::from_slice::<M>(json).map(Box::new)
}

/// The JSON schema (draft 2020-12) of a message type.
pub fn schema<M: Message>() -> Vec<u8> {
    let schema = schemars::schema_for!(M);
    serde_json::to_vec_pretty(&schema).unwrap_or_default()
}

/// What a message type must offer for its JSON form.
pub trait Json: Serialize + DeserializeOwned + schemars::JsonSchema {}
impl<T: Serialize + DeserializeOwned + schemars::JsonSchema> Json for T {}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testing::zeroed;
    use crate::{PlanMsg, RobotStateMsg, SceneMsg};
    use copycell_model::samples::{plan, scene};

    /// The JSON form reads back to the same message: the same domain value, and the same
    /// JSON again.
    fn round_trip<M: Message>(msg: &M) -> Box<M> {
        let json = to_json(msg);
        let back = from_json::<M>(&json).unwrap();
        assert_eq!(to_json(&*back), json);
        back
    }

    #[test]
    fn scenes_and_plans_round_trip_and_leave_unused_slots_out() {
        let s = scene(3, true);
        let mut msg = zeroed::<SceneMsg>();
        msg.fill(&s, s.id()).unwrap();
        msg.header.sequence = 41;
        let back = round_trip(&*msg);
        assert_eq!(back.to_domain().unwrap(), s);
        assert_eq!(back.header, msg.header);
        let value: serde_json::Value = serde_json::from_slice(&to_json(&*msg)).unwrap();
        assert_eq!(value["layout"].as_array().unwrap().len(), 3);
        assert_eq!(value["name"], s.name.as_str());

        let p = plan(5);
        let mut msg = zeroed::<PlanMsg>();
        msg.fill(&p, p.id()).unwrap();
        assert_eq!(round_trip(&*msg).to_domain().unwrap(), p);
    }

    #[test]
    fn a_slot_that_is_not_all_zero_bytes_is_kept() {
        let mut msg = zeroed::<SceneMsg>();
        msg.target[5].score = -0.0;
        let back = round_trip(&*msg);
        assert_eq!(back.target[5].score.to_bits(), (-0.0f64).to_bits());
        let mut msg = zeroed::<SceneMsg>();
        msg.target[0].type_name = bytemuck::cast([0xffu8; 32]);
        assert_eq!(bytemuck::bytes_of(&round_trip(&*msg).target[0].type_name), &[0xff; 32]);
    }

    #[test]
    fn too_many_entries_or_a_bad_field_are_refused() {
        let mut value: serde_json::Value = serde_json::from_slice(&to_json(&*zeroed::<SceneMsg>())).unwrap();
        value["layout"] = serde_json::Value::Array(vec![value["camera"].clone(); 65]);
        assert!(from_json::<SceneMsg>(value.to_string().as_bytes()).is_err());
        let mut value: serde_json::Value = serde_json::from_slice(&to_json(&*zeroed::<RobotStateMsg>())).unwrap();
        value["q"] = serde_json::json!([1, 2]);
        assert!(from_json::<RobotStateMsg>(value.to_string().as_bytes()).is_err());
        assert!(from_json::<RobotStateMsg>(b"{").is_err());
    }

    #[test]
    fn each_message_type_has_a_schema_naming_its_fields() {
        let doc: serde_json::Value = serde_json::from_slice(&schema::<RobotStateMsg>()).unwrap();
        assert_eq!(doc["title"], "RobotStateMsg");
        for field in ["header", "q", "qd", "tcp", "robot_mode", "command_delivery"] {
            assert!(doc["properties"][field].is_object(), "{field}");
        }
        let doc: serde_json::Value = serde_json::from_slice(&schema::<SceneMsg>()).unwrap();
        assert_eq!(doc["properties"]["layout"]["type"], "array");
    }

    /// What any input must give: a refusal, or a message whose JSON reads back the same.
    fn refused_or_exact<M: Message>(bytes: &[u8]) {
        if let Ok(m) = from_json::<M>(bytes) {
            round_trip(&*m);
        }
    }

    proptest::proptest! {
        #[test]
        fn arbitrary_bytes_are_refused_or_read_back_exactly(bytes in proptest::collection::vec(0u8..=255, 0..512)) {
            refused_or_exact::<SceneMsg>(&bytes);
            refused_or_exact::<RobotStateMsg>(&bytes);
        }

        #[test]
        fn a_changed_or_cut_message_is_refused_or_read_back_exactly(at in 0usize..4096, byte in 0u8..=255, cut in proptest::bool::ANY) {
            let s = scene(4, true);
            let mut msg = zeroed::<SceneMsg>();
            msg.fill(&s, s.id()).unwrap();
            let mut json = to_json(&*msg);
            let at = at % json.len();
            if cut { json.truncate(at) } else { json[at] = byte }
            refused_or_exact::<SceneMsg>(&json);
        }
    }
}
