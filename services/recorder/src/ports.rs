//! The one table from a topic's sample type to code typed by it, shared by the recorder and
//! the viewer (both open every input of their graph entry by the type it carries).

use crate::Recordable;
use crate::foxglove::Feed;
use remora_msgs::{
    AutopilotStatus, CarrierEstimate, CarrierTelemetry, FollowerState, GroundTruth,
    MarkerMeasurement, Message, RateThrustCommand, SupervisorCommand, Topic, TopicInfo,
    VelocityReference,
};

/// What to build for one input, per sample type.
pub trait ByType {
    type Out;
    /// A topic of fixed-size samples `T`.
    fn sample<T: Message + Recordable + Feed>(self, topic: Topic<T>) -> Self::Out;
    /// The camera-frame topic (FrameHeader + pixels).
    fn frame(self) -> Self::Out;
}

/// `build` for the sample type of `topic`: one arm per type of `remora_msgs::TOPICS` (a topic
/// of a new type needs its arm here, a `Recordable` and a `Feed`); an error naming the topic
/// and the type otherwise.
pub fn by_type<B: ByType>(topic: TopicInfo, build: B) -> Result<B::Out, String> {
    if topic.type_name == remora_msgs::FRAME_TYPE_NAME {
        return Ok(build.frame());
    }
    macro_rules! arms {
        ($($ty:ty),*) => {
            $(if topic.type_name == <$ty as Message>::TYPE_NAME {
                return Ok(build.sample(Topic::<$ty>::new(topic.name)));
            })*
        };
    }
    arms!(
        FollowerState,
        MarkerMeasurement,
        CarrierEstimate,
        CarrierTelemetry,
        VelocityReference,
        RateThrustCommand,
        SupervisorCommand,
        AutopilotStatus,
        GroundTruth
    );
    Err(format!(
        "topic {}: no sample type {} in remora_recorder::ports::by_type",
        topic.name, topic.type_name
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Names the type each arm was built for.
    struct TypeName;
    impl ByType for TypeName {
        type Out = &'static str;
        fn sample<T: Message + Recordable + Feed>(self, topic: Topic<T>) -> &'static str {
            assert_eq!(topic.type_name, <T as Message>::TYPE_NAME);
            <T as Message>::TYPE_NAME
        }
        fn frame(self) -> &'static str {
            remora_msgs::FRAME_TYPE_NAME
        }
    }

    #[test]
    fn every_topic_has_its_arm_and_an_unknown_type_is_named() {
        for t in remora_msgs::TOPICS {
            assert_eq!(by_type(t, TypeName).unwrap(), t.type_name, "{}", t.name);
        }
        let bogus = TopicInfo {
            name: "bogus",
            type_name: "remora.Bogus.v1",
        };
        let e = by_type(bogus, TypeName).unwrap_err();
        assert!(e.contains("bogus") && e.contains("remora.Bogus.v1"), "{e}");
    }
}
