//! Geodetic positions (MAVLink's 1e-7° latitude/longitude, altitude AMSL) ↔ the Follower's
//! local ENU frame, on the local tangent plane of a common origin. Pure.
//!
//! The conversion is ArduPilot's `Location` (and, to below a millimetre at these ranges,
//! PX4's `map_projection`): flat earth, 1e-7° of latitude = [`LOCATION_SCALING_FACTOR`] m,
//! longitude scaled by the cosine of the origin's latitude, up = altitude − origin altitude.
//! Its error grows with the square of the distance: ≈ 2 mm at 100 m, ≈ 0.2 m at 1 km (at 47°
//! latitude); a fix farther than [`MAX_RANGE_M`] from the origin is refused, not converted.

use remora_core::Vec3;

/// Metres per 1e-7 degree of latitude (ArduPilot's LOCATION_SCALING_FACTOR: the WGS-84
/// equatorial radius, 6 378 137 m, times π/180 · 1e-7).
pub const LOCATION_SCALING_FACTOR: f64 = 0.011_131_884_502_145_034;

/// Largest horizontal distance from the origin that is converted, m. Beyond it the flat-earth
/// error exceeds metres and the position is certainly not the Carrier's near this Follower.
pub const MAX_RANGE_M: f64 = 10_000.0;

/// Largest |altitude − origin altitude| that is converted, m.
pub const MAX_HEIGHT_M: f64 = 10_000.0;

/// The origin of the local ENU frame: the Follower autopilot's `GPS_GLOBAL_ORIGIN` (its EKF
/// origin, where its LOCAL_POSITION_NED / ODOMETRY are zero).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GeoOrigin {
    /// Latitude, 1e-7 deg, |·| ≤ 89e7 (the tangent plane needs cos(latitude) > 0).
    pub lat_e7: i32,
    /// Longitude, 1e-7 deg, |·| ≤ 180e7.
    pub lon_e7: i32,
    /// Altitude above mean sea level, m, finite.
    pub alt_m: f64,
}

/// Why a geodetic position was not converted.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum GeoError {
    /// Latitude outside ±90° (origin: ±89°) or longitude outside ±180°, 1e-7 deg.
    OutOfRange { lat_e7: i32, lon_e7: i32 },
    /// Latitude and longitude both exactly 0: the "no position" of an autopilot without a fix.
    NoFix,
    /// Non-finite altitude.
    NonFinite,
    /// Farther than [`MAX_RANGE_M`] horizontally or [`MAX_HEIGHT_M`] vertically, m.
    TooFar { distance_m: f64 },
}

impl std::fmt::Display for GeoError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            GeoError::OutOfRange { lat_e7, lon_e7 } => write!(
                f,
                "latitude {} / longitude {} (1e-7 deg) out of range (|lat| <= 90 deg, |lon| <= 180 deg)",
                lat_e7, lon_e7
            ),
            GeoError::NoFix => write!(f, "latitude and longitude 0 (no fix)"),
            GeoError::NonFinite => write!(f, "non-finite altitude"),
            GeoError::TooFar { distance_m } => write!(
                f,
                "{distance_m:.0} m from the origin (at most {MAX_RANGE_M} m horizontally, {MAX_HEIGHT_M} m vertically)"
            ),
        }
    }
}

fn check_lat_lon(lat_e7: i32, lon_e7: i32, max_lat_deg: f64) -> Result<(), GeoError> {
    if f64::from(lat_e7).abs() > max_lat_deg * 1e7 || f64::from(lon_e7).abs() > 180e7 {
        return Err(GeoError::OutOfRange { lat_e7, lon_e7 });
    }
    if lat_e7 == 0 && lon_e7 == 0 {
        return Err(GeoError::NoFix);
    }
    Ok(())
}

impl GeoOrigin {
    /// An origin, checked: |latitude| ≤ 89°, |longitude| ≤ 180°, not (0, 0), finite altitude.
    pub fn new(lat_e7: i32, lon_e7: i32, alt_m: f64) -> Result<Self, GeoError> {
        check_lat_lon(lat_e7, lon_e7, 89.0)?;
        if !alt_m.is_finite() {
            return Err(GeoError::NonFinite);
        }
        Ok(Self {
            lat_e7,
            lon_e7,
            alt_m,
        })
    }

    /// Parses `LAT,LON,ALT` (degrees, degrees, metres), as `arducopter --home` takes it (a
    /// fourth field, the yaw, is accepted and ignored).
    pub fn parse(s: &str) -> Result<Self, String> {
        let bad = || {
            format!(
                "expected LAT,LON,ALT[,YAW] in degrees and metres, |LAT| <= 89, |LON| <= 180 (got {s:?})"
            )
        };
        let f: Vec<f64> = s
            .split(',')
            .map(|x| x.trim().parse::<f64>())
            .collect::<Result<_, _>>()
            .map_err(|_| bad())?;
        if !(3..=4).contains(&f.len()) || f.iter().any(|v| !v.is_finite()) {
            return Err(bad());
        }
        if f[0].abs() > 89.0 || f[1].abs() > 180.0 {
            return Err(bad());
        }
        Self::new(
            (f[0] * 1e7).round() as i32,
            (f[1] * 1e7).round() as i32,
            f[2],
        )
        .map_err(|_| bad())
    }

    fn lon_scale(&self) -> f64 {
        (f64::from(self.lat_e7) * 1e-7).to_radians().cos()
    }

    /// The ENU position of a location, m, without range checks (for a location known to be
    /// near, e.g. a simulator's own).
    pub fn enu_unchecked(&self, lat_e7: i32, lon_e7: i32, alt_m: f64) -> Vec3 {
        let north = f64::from(lat_e7.wrapping_sub(self.lat_e7)) * LOCATION_SCALING_FACTOR;
        let east = f64::from(lon_e7.wrapping_sub(self.lon_e7))
            * LOCATION_SCALING_FACTOR
            * self.lon_scale();
        Vec3::new(east, north, alt_m - self.alt_m)
    }

    /// The ENU position of a location, m: checked ranges (see [`GeoError`]).
    pub fn enu(&self, lat_e7: i32, lon_e7: i32, alt_m: f64) -> Result<Vec3, GeoError> {
        check_lat_lon(lat_e7, lon_e7, 90.0)?;
        if !alt_m.is_finite() {
            return Err(GeoError::NonFinite);
        }
        let p = self.enu_unchecked(lat_e7, lon_e7, alt_m);
        let horizontal = p.x.hypot(p.y);
        if horizontal > MAX_RANGE_M || p.z.abs() > MAX_HEIGHT_M {
            return Err(GeoError::TooFar {
                distance_m: horizontal.max(p.z.abs()),
            });
        }
        Ok(p)
    }

    /// The location of an ENU position, the inverse of [`GeoOrigin::enu`]: (latitude 1e-7 deg,
    /// longitude 1e-7 deg, altitude AMSL m), rounded to 1e-7° (≈ 1.1 cm).
    pub fn location(&self, enu: &Vec3) -> (i32, i32, f64) {
        let dlat = (enu.y / LOCATION_SCALING_FACTOR).round() as i32;
        let dlon = (enu.x / (LOCATION_SCALING_FACTOR * self.lon_scale())).round() as i32;
        (
            self.lat_e7.wrapping_add(dlat),
            self.lon_e7.wrapping_add(dlon),
            self.alt_m + enu.z,
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The great-circle (haversine) east/north offset on a sphere of WGS-84's equatorial radius:
    /// an independent check of the flat-earth formula.
    fn spherical_en(lat0: f64, lon0: f64, lat: f64, lon: f64) -> (f64, f64) {
        const R: f64 = 6_378_137.0;
        let (p0, p1) = (lat0.to_radians(), lat.to_radians());
        let dl = (lon - lon0).to_radians();
        let a = ((p1 - p0) / 2.0).sin().powi(2) + p0.cos() * p1.cos() * (dl / 2.0).sin().powi(2);
        let d = 2.0 * R * a.sqrt().asin();
        let bearing =
            (dl.sin() * p1.cos()).atan2(p0.cos() * p1.sin() - p0.sin() * p1.cos() * dl.cos());
        (d * bearing.sin(), d * bearing.cos())
    }

    #[test]
    fn a_known_lat_lon_offset_is_metres_east_north_up() {
        // PX4 SITL's default home (Zürich), and a point 1e-4° north and 1e-4° east, 2.5 m up.
        let o = GeoOrigin::parse("47.397742,8.545594,488").unwrap();
        let p = o
            .enu(o.lat_e7 + 1000, o.lon_e7 + 1000, 490.5)
            .expect("near");
        // 1e-4° of latitude is 11.132 m; of longitude, cos(47.4°) of that.
        assert!((p.y - 11.131_884_5).abs() < 1e-6, "{p}");
        assert!((p.x - 11.131_884_5 * 47.397742f64.to_radians().cos()).abs() < 1e-6);
        assert!((p.z - 2.5).abs() < 1e-12);
        let (e, n) = spherical_en(47.397742, 8.545594, 47.397842, 8.545694);
        assert!(
            (p.x - e).abs() < 2e-3 && (p.y - n).abs() < 2e-3,
            "{p} vs {e}, {n}"
        );
        // a southern-hemisphere origin, 8 m west and 6 m south (a rendezvous start)
        let o = GeoOrigin::parse("-35.363262,149.165237,584").unwrap();
        let (lat, lon, alt) = o.location(&Vec3::new(-8.0, -6.0, 1.0));
        let p = o.enu(lat, lon, alt).unwrap();
        assert!((p - Vec3::new(-8.0, -6.0, 1.0)).norm() < 0.01, "{p}");
        let (e, n) = spherical_en(
            -35.363262,
            149.165237,
            f64::from(lat) * 1e-7,
            f64::from(lon) * 1e-7,
        );
        assert!(
            (p.x - e).abs() < 2e-3 && (p.y - n).abs() < 2e-3,
            "{p} vs {e}, {n}"
        );
    }

    #[test]
    fn out_of_range_no_fix_and_far_positions_are_refused() {
        let o = GeoOrigin::parse("47.397742,8.545594,488").unwrap();
        assert_eq!(o.enu(0, 0, 0.0), Err(GeoError::NoFix));
        assert!(matches!(
            o.enu(910_000_000, 0, 0.0),
            Err(GeoError::OutOfRange { .. })
        ));
        assert!(matches!(
            o.enu(o.lat_e7, 1_800_000_001, 0.0),
            Err(GeoError::OutOfRange { .. })
        ));
        assert_eq!(
            o.enu(o.lat_e7, o.lon_e7, f64::NAN),
            Err(GeoError::NonFinite)
        );
        // 0.1° north ≈ 11 km
        assert!(matches!(
            o.enu(o.lat_e7 + 1_000_000, o.lon_e7, 488.0),
            Err(GeoError::TooFar { .. })
        ));
        assert!(matches!(
            o.enu(o.lat_e7, o.lon_e7, 20_000.0),
            Err(GeoError::TooFar { .. })
        ));
        assert!(GeoOrigin::new(0, 0, 0.0).is_err());
        assert!(GeoOrigin::new(895_000_000, 0, 0.0).is_err());
        for bad in ["", "1,2", "a,b,c", "95,0,0", "1,2,3,4,5", "1,nan,3"] {
            let e = GeoOrigin::parse(bad).unwrap_err();
            assert!(e.contains("LAT,LON,ALT"), "{bad}: {e}");
        }
    }
}
