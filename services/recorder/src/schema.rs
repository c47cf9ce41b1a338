//! The recorded types and their JSON Schemas (MCAP schema encoding `jsonschema`).
//!
//! A schema is derived from an example value of the type as serde serialises it: objects map to
//! `object` with every field required, fixed-size arrays to `array` with `minItems = maxItems`,
//! unsigned integers to `integer` (≥ 0) and floats to `number`. Since the sample types are plain
//! `#[repr(C)]` structs of numbers and arrays, that describes them exactly, with the field names
//! serde writes, so the schema can never drift from the type.

use remora_core::{Mat3, Quat, Vec3};
use remora_msgs::{
    AutopilotStatus, BodyTruth, CarrierEstimate, CarrierStatus, CarrierTelemetry, Contact,
    FollowerState, FrameHeader, GroundTruth, GuidanceMode, Header, MarkerMeasurement,
    RateThrustCommand, SupervisorCommand, SupervisorState, VelocityReference,
};
use serde::Serialize;
use serde::de::DeserializeOwned;
use serde_json::{Map, Value, json};

/// A type the recorder writes: serde both ways, an iceoryx2 type name, and an example value to
/// derive its JSON Schema from.
pub trait Recordable: Serialize + DeserializeOwned + Copy + 'static {
    /// The iceoryx2 type name (`remora.<Name>.v1`), also the MCAP schema name.
    const TYPE_NAME: &'static str;
    /// The topic it is recorded from.
    const TOPIC: &'static str;
    /// Any value of the type with floats where the type has floats (zeros are fine).
    fn example() -> Self;
    /// Checks the content (`Message::validate`, or `FrameHeader::validate`).
    fn check(&self) -> Result<(), remora_msgs::SampleError>;
    /// The common header.
    fn common_header(&self) -> &Header;
}

/// The JSON Schema (draft 2020-12) of `T`, titled with its type name.
pub fn json_schema<T: Recordable>() -> Value {
    let example = serde_json::to_value(T::example()).expect("sample types serialise to JSON");
    let mut schema = schema_of(&example);
    if let Value::Object(map) = &mut schema {
        map.insert(
            "$schema".into(),
            json!("https://json-schema.org/draft/2020-12/schema"),
        );
        map.insert("title".into(), json!(T::TYPE_NAME));
        map.insert(
            "description".into(),
            json!(format!(
                "remora sample {} (topic {}); units and frames: remora-msgs",
                T::TYPE_NAME,
                T::TOPIC
            )),
        );
    }
    schema
}

fn schema_of(value: &Value) -> Value {
    match value {
        Value::Object(fields) => {
            let properties: Map<String, Value> = fields
                .iter()
                .map(|(k, v)| (k.clone(), schema_of(v)))
                .collect();
            let required: Vec<Value> = fields.keys().map(|k| json!(k)).collect();
            json!({
                "type": "object",
                "properties": properties,
                "required": required,
                "additionalProperties": false,
            })
        }
        Value::Array(items) => {
            let item = items.first().map(schema_of).unwrap_or_else(|| json!({}));
            json!({
                "type": "array",
                "items": item,
                "minItems": items.len(),
                "maxItems": items.len(),
            })
        }
        Value::Number(n) if n.is_f64() => json!({ "type": "number" }),
        Value::Number(n) if n.is_u64() => json!({ "type": "integer", "minimum": 0 }),
        Value::Number(_) => json!({ "type": "integer" }),
        Value::Bool(_) => json!({ "type": "boolean" }),
        Value::String(_) => json!({ "type": "string" }),
        Value::Null => json!({}),
    }
}

macro_rules! recordable_message {
    ($ty:ty, $example:expr) => {
        impl Recordable for $ty {
            const TYPE_NAME: &'static str = <$ty as remora_msgs::Message>::TYPE_NAME;
            const TOPIC: &'static str = <$ty as remora_msgs::Message>::TOPIC;
            fn example() -> Self {
                $example
            }
            fn check(&self) -> Result<(), remora_msgs::SampleError> {
                remora_msgs::Message::validate(self)
            }
            fn common_header(&self) -> &Header {
                remora_msgs::Message::header(self)
            }
        }
    };
}

// Examples built by the types' own constructors (all zeros, unit quaternions): a schema
// needs only the field names and kinds.
const H: Header = Header {
    seq: 0,
    stamp_ns: 0,
    origin_ns: 0,
    publish_ns: 0,
};
const O: Vec3 = Vec3::new(0.0, 0.0, 0.0);

fn at_rest() -> BodyTruth {
    BodyTruth::at_rest(O)
}

recordable_message!(
    FollowerState,
    FollowerState::new(H, &O, &O, &Quat::identity(), &O)
);
recordable_message!(MarkerMeasurement, MarkerMeasurement::no_detection(H));
recordable_message!(
    CarrierEstimate,
    CarrierEstimate::new(H, CarrierStatus::Initializing, &O, &O, &O, &O, 0.0, 0, 0)
);
recordable_message!(CarrierTelemetry, CarrierTelemetry::new(H, &O, &O, 1));
recordable_message!(
    VelocityReference,
    VelocityReference::new(
        H,
        GuidanceMode::Synchronize,
        &O,
        &O,
        &Mat3::zeros(),
        &O,
        &O,
        0.0
    )
);
recordable_message!(
    RateThrustCommand,
    RateThrustCommand::new(H, GuidanceMode::Synchronize, &O, 0.0)
);
recordable_message!(
    SupervisorCommand,
    SupervisorCommand::new(H, SupervisorState::Idle, false, false, false, 1.0)
);
recordable_message!(
    AutopilotStatus,
    AutopilotStatus {
        header: H,
        last_heartbeat_ns: 0,
        custom_mode: 0,
        armed: 0,
        base_mode: 0,
        offboard_active: 0,
        link_alive: 0,
        landed: 0,
        reserved: [0; 7],
    }
);
recordable_message!(
    GroundTruth,
    GroundTruth::new(H, 0.0, &at_rest(), &at_rest(), 1.0, false, Contact::None)
);

/// Camera frames are recorded by their header only (the pixels are not logged).
impl Recordable for FrameHeader {
    const TYPE_NAME: &'static str = "remora.FrameHeader.v1";
    const TOPIC: &'static str = remora_msgs::TOPIC_CAMERA_FRAME;
    fn example() -> Self {
        FrameHeader::default()
    }
    fn check(&self) -> Result<(), remora_msgs::SampleError> {
        self.validate()
    }
    fn common_header(&self) -> &Header {
        &self.header
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn check_schema<T: Recordable>() {
        let schema = json_schema::<T>();
        assert_eq!(schema["type"], "object");
        assert_eq!(schema["title"], T::TYPE_NAME);
        let props = schema["properties"].as_object().unwrap();
        let example = serde_json::to_value(T::example()).unwrap();
        let fields = example.as_object().unwrap();
        assert_eq!(
            props.keys().collect::<Vec<_>>(),
            fields.keys().collect::<Vec<_>>(),
            "{}",
            T::TYPE_NAME
        );
        assert_eq!(props["header"]["properties"]["seq"]["type"], "integer");
    }

    #[test]
    fn every_schema_lists_every_field_with_its_json_type() {
        // every recorded type: the sample type of each topic of remora_msgs::TOPICS
        struct Check;
        impl crate::ports::ByType for Check {
            type Out = &'static str;
            fn sample<T: remora_msgs::Message + Recordable + crate::foxglove::Feed>(
                self,
                _: remora_msgs::Topic<T>,
            ) -> &'static str {
                check_schema::<T>();
                <T as Recordable>::TYPE_NAME
            }
            fn frame(self) -> &'static str {
                check_schema::<FrameHeader>();
                <FrameHeader as Recordable>::TYPE_NAME
            }
        }
        let mut checked: Vec<_> = remora_msgs::TOPICS
            .iter()
            .map(|t| crate::ports::by_type(*t, Check).unwrap())
            .collect();
        checked.sort();
        checked.dedup();
        assert_eq!(checked.len(), 10, "{checked:?}");
        let s = json_schema::<FollowerState>();
        let pos = &s["properties"]["position_enu_m"];
        assert_eq!(pos["type"], "array");
        assert_eq!(pos["items"]["type"], "number");
        assert_eq!(pos["minItems"], 3);
        assert_eq!(pos["maxItems"], 3);
        let m = json_schema::<MarkerMeasurement>();
        assert_eq!(m["properties"]["detected"]["type"], "integer");
        assert_eq!(m["properties"]["reserved"]["maxItems"], 7);
    }
}
