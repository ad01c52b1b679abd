//! Local ENU (east, north, up) metres <-> WGS84 geodetic coordinates around a fixed origin.
//!
//! In: an origin (latitude, longitude, ellipsoidal altitude) and ENU offsets. Out: geodetic
//! coordinates (and back). The conversion is exact on the WGS84 ellipsoid (ENU -> ECEF ->
//! geodetic), not a flat-earth approximation, so it stays correct far from the origin; the
//! ENU plane itself is the tangent plane at the origin, as in `robot_localization`'s
//! `navsat_transform` "datum" mode.

use nalgebra::{Matrix3, Vector3};
use serde::{Deserialize, Serialize};

/// WGS84 semi-major axis, metres.
const A: f64 = 6_378_137.0;
/// WGS84 flattening.
const F: f64 = 1.0 / 298.257_223_563;
/// First eccentricity squared.
const E2: f64 = F * (2.0 - F);

/// Geodetic origin of the local ENU frame (the world frame: x east, y north, z up).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct GeoOrigin {
    /// Latitude, degrees north.
    pub lat_deg: f64,
    /// Longitude, degrees east.
    pub lon_deg: f64,
    /// Altitude above the WGS84 ellipsoid, metres.
    pub alt_m: f64,
}

impl Default for GeoOrigin {
    /// Near the Bacchus project's vineyard in Lincolnshire, UK.
    fn default() -> Self {
        Self { lat_deg: 53.268, lon_deg: -0.5245, alt_m: 30.0 }
    }
}

fn ecef(lat_deg: f64, lon_deg: f64, alt_m: f64) -> Vector3<f64> {
    let (lat, lon) = (lat_deg.to_radians(), lon_deg.to_radians());
    let n = A / (1.0 - E2 * lat.sin().powi(2)).sqrt();
    Vector3::new((n + alt_m) * lat.cos() * lon.cos(), (n + alt_m) * lat.cos() * lon.sin(), (n * (1.0 - E2) + alt_m) * lat.sin())
}

impl GeoOrigin {
    /// Parses `lat,lon` or `lat,lon,alt` (degrees, degrees, metres; altitude 0 when left out).
    pub fn parse(s: &str) -> crate::Result<Self> {
        let err = |m: String| crate::RecordError::Options { path: "--datum".into(), option: "datum".into(), message: m };
        let v: Vec<f64> = s
            .split(',')
            .map(|x| x.trim().parse::<f64>().map_err(|_| err(format!("`{x}` in `{s}` is not a number"))))
            .collect::<crate::Result<_>>()?;
        let (lat_deg, lon_deg, alt_m) = match v[..] {
            [a, b] => (a, b, 0.0),
            [a, b, c] => (a, b, c),
            _ => return Err(err(format!("`{s}`: expected lat,lon or lat,lon,alt"))),
        };
        if !(lat_deg.abs() <= 90.0 && lon_deg.abs() <= 180.0 && alt_m.is_finite()) {
            return Err(err(format!("`{s}` is not a WGS84 position")));
        }
        Ok(Self { lat_deg, lon_deg, alt_m })
    }

    /// Rows are the east, north and up unit vectors in ECEF: maps ECEF offsets to ENU.
    fn enu_from_ecef(&self) -> Matrix3<f64> {
        let (lat, lon) = (self.lat_deg.to_radians(), self.lon_deg.to_radians());
        let (sl, cl, sp, cp) = (lon.sin(), lon.cos(), lat.sin(), lat.cos());
        Matrix3::new(-sl, cl, 0.0, -sp * cl, -sp * sl, cp, cp * cl, cp * sl, sp)
    }

    /// Geodetic (lat deg, lon deg, alt m) of the point at `enu` metres from the origin.
    pub fn enu_to_geodetic(&self, enu: &Vector3<f64>) -> (f64, f64, f64) {
        let p = ecef(self.lat_deg, self.lon_deg, self.alt_m) + self.enu_from_ecef().transpose() * enu;
        let (x, y, z) = (p.x, p.y, p.z);
        let lon = y.atan2(x);
        let r = x.hypot(y);
        // Fixed-point iteration on latitude; converges to < 1e-12 rad in a few steps at any
        // altitude a ground robot sees.
        let mut lat = z.atan2(r * (1.0 - E2));
        for _ in 0..8 {
            let n = A / (1.0 - E2 * lat.sin().powi(2)).sqrt();
            let h = r * lat.cos() + z * lat.sin() - A * (1.0 - E2 * lat.sin().powi(2)).sqrt();
            lat = z.atan2(r * (1.0 - E2 * n / (n + h)));
        }
        // This altitude formula has no 1/cos(lat) term, so it is well behaved at the poles too.
        let alt = r * lat.cos() + z * lat.sin() - A * (1.0 - E2 * lat.sin().powi(2)).sqrt();
        (lat.to_degrees(), lon.to_degrees(), alt)
    }

    /// ENU metres of a geodetic point relative to the origin (inverse of [`Self::enu_to_geodetic`]).
    pub fn geodetic_to_enu(&self, lat_deg: f64, lon_deg: f64, alt_m: f64) -> Vector3<f64> {
        self.enu_from_ecef() * (ecef(lat_deg, lon_deg, alt_m) - ecef(self.lat_deg, self.lon_deg, self.alt_m))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn origin_maps_to_itself() {
        let o = GeoOrigin::default();
        let (lat, lon, alt) = o.enu_to_geodetic(&Vector3::zeros());
        assert!((lat - o.lat_deg).abs() < 1e-10 && (lon - o.lon_deg).abs() < 1e-10, "{lat} {lon}");
        assert!((alt - o.alt_m).abs() < 1e-6, "{alt}");
    }

    #[test]
    fn offsets_match_local_radii_and_round_trip() {
        let o = GeoOrigin::default();
        let lat = o.lat_deg.to_radians();
        let s = 1.0 - E2 * lat.sin().powi(2);
        let (n_radius, m_radius) = (A / s.sqrt(), A * (1.0 - E2) / s.powf(1.5));
        let (la, lo, _) = o.enu_to_geodetic(&Vector3::new(100.0, 0.0, 0.0));
        let want_dlon = (100.0 / ((n_radius + o.alt_m) * lat.cos())).to_degrees();
        assert!(((lo - o.lon_deg) - want_dlon).abs() < 1e-9 && (la - o.lat_deg).abs() < 1e-6);
        let (la, _, alt) = o.enu_to_geodetic(&Vector3::new(0.0, 100.0, 10.0));
        let want_dlat = (100.0 / (m_radius + o.alt_m)).to_degrees();
        assert!(((la - o.lat_deg) - want_dlat).abs() < 1e-8, "{} {want_dlat}", la - o.lat_deg);
        assert!((alt - (o.alt_m + 10.0)).abs() < 1e-2);
        for enu in [Vector3::new(3.0, -4.0, 0.5), Vector3::new(-2500.0, 1200.0, -3.0)] {
            let (la, lo, al) = o.enu_to_geodetic(&enu);
            assert!((o.geodetic_to_enu(la, lo, al) - enu).norm() < 1e-6);
        }
    }
}
