//! GPS fixes to the local odom frame: a local tangent plane (east, north) at a datum, rotated to
//! odom's axes. Equirectangular on the WGS84 equatorial radius: within a few kilometres of the
//! datum it is accurate to well under a metre, which is all a 15 m map needs.

/// WGS84 equatorial radius [m].
const EARTH_RADIUS_M: f64 = 6_378_137.0;

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GeoDatum {
    /// Where odom's origin is [deg].
    pub latitude_deg: f64,
    pub longitude_deg: f64,
    /// Heading of odom's x axis, counter-clockwise from east [deg] (0: odom is ENU).
    pub yaw_deg: f64,
}

impl GeoDatum {
    /// Parses "LAT,LON" or "LAT,LON,YAW_DEG".
    pub fn parse(s: &str) -> Result<GeoDatum, String> {
        let v: Vec<f64> = s
            .split(',')
            .map(|x| x.trim().parse::<f64>().map_err(|e| format!("{x:?}: {e}")))
            .collect::<Result<_, _>>()?;
        let d = match v[..] {
            [lat, lon] => GeoDatum { latitude_deg: lat, longitude_deg: lon, yaw_deg: 0.0 },
            [lat, lon, yaw] => GeoDatum { latitude_deg: lat, longitude_deg: lon, yaw_deg: yaw },
            _ => return Err(format!("expected LAT,LON[,YAW_DEG], got {} numbers", v.len())),
        };
        if !(d.latitude_deg.abs() < 89.0 && d.longitude_deg.abs() <= 180.0 && d.yaw_deg.is_finite()) {
            return Err(format!("latitude must be within ±89°, longitude within ±180°: {s:?}"));
        }
        Ok(d)
    }

    /// The odom (x, y) [m] of a fix at (latitude, longitude) [deg].
    pub fn to_local(&self, latitude_deg: f64, longitude_deg: f64) -> (f64, f64) {
        let dlon = (longitude_deg - self.longitude_deg + 540.0).rem_euclid(360.0) - 180.0;
        let east = dlon.to_radians() * EARTH_RADIUS_M * self.latitude_deg.to_radians().cos();
        let north = (latitude_deg - self.latitude_deg).to_radians() * EARTH_RADIUS_M;
        let (s, c) = self.yaw_deg.to_radians().sin_cos();
        (c * east + s * north, -s * east + c * north)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fixes_to_metres() {
        let d = GeoDatum::parse("40.7128, -74.0060").unwrap();
        let (x, y) = d.to_local(40.7128 + 1e-4, -74.0060);
        assert!(x.abs() < 1e-6 && (y - 11.132).abs() < 0.01, "0.0001° north is 11.13 m: {x} {y}");
        let (x, y) = d.to_local(40.7128, -74.0060 + 1e-4);
        assert!((x - 11.132 * 40.7128f64.to_radians().cos()).abs() < 0.01 && y.abs() < 1e-6);
        // odom's x axis pointing north: north is +x.
        let r = GeoDatum { yaw_deg: 90.0, ..d };
        let (x, y) = r.to_local(40.7128 + 1e-4, -74.0060);
        assert!((x - 11.132).abs() < 0.01 && y.abs() < 1e-6, "{x} {y}");
        assert!(GeoDatum::parse("91,0").is_err() && GeoDatum::parse("1").is_err() && GeoDatum::parse("a,b").is_err());
    }
}
