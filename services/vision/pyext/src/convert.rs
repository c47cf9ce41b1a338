//! Field-by-field conversions between remora-msgs samples and plain values (the Python dicts of
//! the extension module, the JSON lines of `remora-marker-echo`). No PyO3 here.

use remora_msgs::{GroundTruth, Header, MarkerMeasurement, SampleError};
use serde_json::{Value, json};

/// The producer's [`MarkerMeasurement`] (the publisher stamps `seq`/`publish_ns`), validated
/// ([`MarkerMeasurement::validate`]: finite, ranges, flags, z > 0 when detected, a symmetric
/// positive semi-definite covariance). A non-detection must carry zero measurement fields:
/// others are refused rather than silently dropped.
pub fn checked_marker(given: MarkerMeasurement) -> Result<MarkerMeasurement, SampleError> {
    given.validate()?;
    if given.detected == 0 && given != MarkerMeasurement::no_detection(given.header) {
        return Err(SampleError::OutOfRange {
            field: "detected",
            value: 0.0,
            expected: "1 when measurement fields are given (a non-detection carries zeros)",
        });
    }
    Ok(given)
}

fn header_json(h: &Header) -> Value {
    json!({"seq": h.seq, "stamp_ns": h.stamp_ns, "origin_ns": h.origin_ns, "publish_ns": h.publish_ns})
}

/// Every field of a received [`MarkerMeasurement`] (floats in shortest round-trip form, so a
/// JSON reader gets the identical f64).
pub fn marker_json(m: &MarkerMeasurement) -> Value {
    json!({
        "type": <MarkerMeasurement as remora_msgs::Message>::TYPE_NAME,
        "header": header_json(&m.header),
        "position_camera_m": m.position_camera_m,
        "covariance_camera_m2": m.covariance_camera_m2,
        "corners_px": m.corners_px,
        "roi_px": m.roi_px,
        "reprojection_error_px": m.reprojection_error_px,
        "quality": m.quality,
        "marker_id": m.marker_id,
        "flags": m.flags,
        "detected": m.detected,
        "reserved": m.reserved,
    })
}

/// Every field of a [`GroundTruth`].
pub fn ground_truth_json(g: &GroundTruth) -> Value {
    json!({
        "type": "remora.GroundTruth.v1",
        "header": header_json(&g.header),
        "sim_time_s": g.sim_time_s,
        "follower_position_enu_m": g.follower_position_enu_m,
        "follower_velocity_enu_m_s": g.follower_velocity_enu_m_s,
        "follower_attitude_enu_flu": g.follower_attitude_enu_flu,
        "follower_body_rate_flu_rad_s": g.follower_body_rate_flu_rad_s,
        "carrier_position_enu_m": g.carrier_position_enu_m,
        "carrier_velocity_enu_m_s": g.carrier_velocity_enu_m_s,
        "carrier_acceleration_enu_m_s2": g.carrier_acceleration_enu_m_s2,
        "carrier_attitude_enu_flu": g.carrier_attitude_enu_flu,
        "deck_radius_m": g.deck_radius_m,
        "armed": g.armed,
        "contact": g.contact,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use remora_core::{Mat3, Vec3};

    fn detection() -> MarkerMeasurement {
        let covariance = Mat3::new(4e-6, 1e-6, 0.0, 1e-6, 4e-6, 0.0, 0.0, 0.0, 1e-4);
        MarkerMeasurement::detection(
            Header::stamped(10, 10),
            7,
            &Vec3::new(0.1, -0.2, 1.5),
            &covariance,
            0.3,
            0.9,
            remora_msgs::MARKER_FLAG_SUBPIXEL,
        )
        .with_image(
            [
                [150.0, 110.0],
                [170.0, 110.0],
                [170.0, 130.0],
                [150.0, 130.0],
            ],
            [120.0, 80.0, 200.0, 160.0],
        )
    }

    /// `detection()`'s stamps with every measurement field zero: a valid non-detection.
    fn non_detection() -> MarkerMeasurement {
        MarkerMeasurement::no_detection(detection().header)
    }

    #[test]
    fn a_detection_converts_field_for_field() {
        let m = checked_marker(detection()).unwrap();
        assert_eq!(m.position_camera_m, [0.1, -0.2, 1.5]);
        assert_eq!(m.covariance_camera_m2, detection().covariance_camera_m2);
        assert_eq!((m.marker_id, m.flags, m.detected), (7, 1, 1));
        assert_eq!(
            (m.header.stamp_ns, m.header.origin_ns, m.header.seq),
            (10, 10, 0)
        );
    }

    #[test]
    fn non_finite_values_are_refused() {
        for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
            let mut f = detection();
            f.position_camera_m[0] = bad;
            assert!(matches!(
                checked_marker(f),
                Err(SampleError::NonFinite { .. })
            ));
            let mut f = detection();
            f.reprojection_error_px = bad;
            assert!(checked_marker(f).is_err());
            let mut f = non_detection();
            f.position_camera_m = [0.0, 0.0, bad];
            assert!(checked_marker(f).is_err(), "non-detection with {bad}");
        }
    }

    #[test]
    fn a_non_detection_must_carry_zeros() {
        let mut f = detection();
        f.detected = 0;
        assert!(checked_marker(f).is_err());
        let f = non_detection();
        assert_eq!(checked_marker(f).unwrap().detected, 0);
    }

    #[test]
    fn an_asymmetric_or_indefinite_covariance_is_refused() {
        let mut f = detection();
        f.covariance_camera_m2[1] = 2e-6; // a_01 != a_10
        assert!(matches!(
            checked_marker(f),
            Err(SampleError::OutOfRange {
                field: "covariance_camera_m2",
                ..
            })
        ));
        let mut f = detection();
        f.covariance_camera_m2[8] = -1e-4;
        assert!(checked_marker(f).is_err());
        let mut f = detection();
        f.covariance_camera_m2[4] = f64::NAN;
        assert!(checked_marker(f).is_err());
    }

    #[test]
    fn corners_and_roi_convert_and_bad_ones_are_refused() {
        let m = checked_marker(detection()).unwrap();
        assert_eq!(m.corners_px, detection().corners_px);
        assert_eq!(m.roi_px, detection().roi_px);
        let mut f = detection();
        f.corners_px[3] = f64::NAN;
        assert!(matches!(
            checked_marker(f),
            Err(SampleError::NonFinite { .. })
        ));
        let mut f = detection();
        f.roi_px = [200.0, 80.0, 120.0, 160.0]; // x0 > x1
        assert!(checked_marker(f).is_err());
    }

    #[test]
    fn behind_the_camera_is_refused() {
        let mut f = detection();
        f.position_camera_m[2] = -1.0;
        assert!(checked_marker(f).is_err());
    }

    #[test]
    fn json_keeps_every_float_exactly() {
        let mut f = detection();
        f.position_camera_m = [0.1 + 0.2, 1.0 / 3.0, 2.0_f64.sqrt()];
        let j = marker_json(&checked_marker(f).unwrap());
        let back: Vec<f64> = serde_json::from_value(j["position_camera_m"].clone()).unwrap();
        assert_eq!(back, f.position_camera_m.to_vec());
    }
}
