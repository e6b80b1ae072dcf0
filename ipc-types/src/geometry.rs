//! Geometry shared by the plant's truth checks, the planners and the evaluation: the truck's
//! rectangular footprint against circular obstacles, and the local-frame ↔ WGS84 conversion used
//! by the GPS model and the estimator.

/// The truck's footprint: a rectangle rigidly attached to the reference point (the rear axle).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Footprint {
    /// Distance from the reference point forward to the front bumper [m].
    pub front_m: f64,
    /// Distance from the reference point backward to the rear end [m].
    pub rear_m: f64,
    /// Half the vehicle width [m].
    pub half_width_m: f64,
}

impl Footprint {
    /// Signed distance from the footprint at pose `(x, y, heading)` to the boundary of the
    /// circle `(cx, cy, r)`: positive when apart, negative when they overlap.
    pub fn circle_clearance(&self, x: f64, y: f64, heading: f64, cx: f64, cy: f64, r: f64) -> f64 {
        let (s, c) = heading.sin_cos();
        let dx = cx - x;
        let dy = cy - y;
        // Circle centre in the vehicle frame, relative to the rectangle's centre.
        let lx = c * dx + s * dy - 0.5 * (self.front_m - self.rear_m);
        let ly = -s * dx + c * dy;
        let hx = 0.5 * (self.front_m + self.rear_m);
        let hy = self.half_width_m;
        let qx = lx.abs() - hx;
        let qy = ly.abs() - hy;
        let outside = (qx.max(0.0).powi(2) + qy.max(0.0).powi(2)).sqrt();
        let inside = qx.max(qy).min(0.0);
        outside + inside - r
    }

    /// Radius of the circle about the rectangle's centre that covers the whole footprint [m].
    pub fn bounding_radius(&self) -> f64 {
        let hx = 0.5 * (self.front_m + self.rear_m);
        (hx * hx + self.half_width_m * self.half_width_m).sqrt()
    }

    /// Smallest signed distance of the footprint's corners at pose `(x, y, heading)` inside the
    /// box `[x_min, x_max] × [y_min, y_max]`: positive when the whole rectangle is inside.
    pub fn box_clearance(&self, x: f64, y: f64, heading: f64, b: [f64; 4]) -> f64 {
        let (s, c) = heading.sin_cos();
        self.box_clearance_sc(x, y, s, c, b)
    }

    /// [`Self::box_clearance`] with the heading's sine `s` and cosine `c` given.
    pub fn box_clearance_sc(&self, x: f64, y: f64, s: f64, c: f64, b: [f64; 4]) -> f64 {
        let [x_min, x_max, y_min, y_max] = b;
        let mut m = f64::INFINITY;
        for lx in [self.front_m, -self.rear_m] {
            for ly in [self.half_width_m, -self.half_width_m] {
                let px = x + c * lx - s * ly;
                let py = y + s * lx + c * ly;
                m = m
                    .min(px - x_min)
                    .min(x_max - px)
                    .min(py - y_min)
                    .min(y_max - py);
            }
        }
        m
    }

    /// Offset of the rectangle's centre ahead of the reference point [m].
    pub fn centre_offset(&self) -> f64 {
        0.5 * (self.front_m - self.rear_m)
    }
}

/// True when some part of the circle `(dx, dy, r)` (centre relative to the sensor) lies inside a
/// sensor's field of view: nearest point within `range_m`, and the circle's angular extent
/// (its centre's bearing from `heading`, ± asin(r / d)) overlapping ±`half_fov`. A big obstacle
/// beside the truck is seen by the part of it that is in the beam, not only once its centre is.
pub fn circle_in_view(dx: f64, dy: f64, r: f64, heading: f64, range_m: f64, half_fov: f64) -> bool {
    let d = dx.hypot(dy);
    if d - r > range_m {
        return false;
    }
    if d <= r {
        return true;
    }
    let bearing = wrap_angle(dy.atan2(dx) - heading);
    bearing.abs() - (r / d).asin() <= half_fov
}

/// Where a radar sits on the truck and what it covers: `mount_x_m` ahead of the rear axle
/// along the body axis, facing `mount_yaw_rad` from the heading, out to `range_m` within
/// ±`half_fov_rad`. The plant, the estimator and the evaluation share this one visibility rule.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RadarMount {
    /// Mounting distance ahead of the rear axle [m] (negative: behind it).
    pub mount_x_m: f64,
    /// Boresight relative to the heading [rad].
    pub mount_yaw_rad: f64,
    /// Largest range [m].
    pub range_m: f64,
    /// Half the field of view [rad].
    pub half_fov_rad: f64,
}

impl RadarMount {
    /// The radar's position for a truck at `(x, y)` with heading `psi`.
    pub fn position(&self, x: f64, y: f64, psi: f64) -> (f64, f64) {
        let (s, c) = psi.sin_cos();
        (x + self.mount_x_m * c, y + self.mount_x_m * s)
    }

    /// True when some part of the circle `(ox, oy, r)` is in view ([`circle_in_view`]).
    pub fn sees(&self, x: f64, y: f64, psi: f64, ox: f64, oy: f64, r: f64) -> bool {
        let (rx, ry) = self.position(x, y, psi);
        circle_in_view(
            ox - rx,
            oy - ry,
            r,
            psi + self.mount_yaw_rad,
            self.range_m,
            self.half_fov_rad,
        )
    }
}

/// Mean Earth radius used by the flat-Earth conversion [m] (WGS84 semi-major axis).
pub const EARTH_RADIUS_M: f64 = 6_378_137.0;

/// Local east-north frame anchored at a WGS84 origin (equirectangular projection, accurate to
/// centimetres over the few hundred metres of a scenario map).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LocalFrame {
    /// Origin latitude [deg].
    pub origin_lat_deg: f64,
    /// Origin longitude [deg].
    pub origin_lon_deg: f64,
}

impl LocalFrame {
    /// Local `(x east, y north)` [m] to `(lat, lon)` [deg].
    pub fn to_wgs84(&self, x: f64, y: f64) -> (f64, f64) {
        let lat0 = self.origin_lat_deg.to_radians();
        let lat = self.origin_lat_deg + (y / EARTH_RADIUS_M).to_degrees();
        let lon = self.origin_lon_deg + (x / (EARTH_RADIUS_M * lat0.cos())).to_degrees();
        (lat, lon)
    }

    /// `(lat, lon)` [deg] to local `(x east, y north)` [m].
    pub fn to_local(&self, lat_deg: f64, lon_deg: f64) -> (f64, f64) {
        let lat0 = self.origin_lat_deg.to_radians();
        let y = (lat_deg - self.origin_lat_deg).to_radians() * EARTH_RADIUS_M;
        let x = (lon_deg - self.origin_lon_deg).to_radians() * EARTH_RADIUS_M * lat0.cos();
        (x, y)
    }
}

/// Wraps an angle to `(-π, π]`.
pub fn wrap_angle(a: f64) -> f64 {
    let two_pi = 2.0 * core::f64::consts::PI;
    let mut r = a % two_pi;
    if r > core::f64::consts::PI {
        r -= two_pi;
    } else if r <= -core::f64::consts::PI {
        r += two_pi;
    }
    r
}

#[cfg(test)]
mod tests {
    use super::*;

    const FP: Footprint = Footprint {
        front_m: 4.6,
        rear_m: 0.5,
        half_width_m: 1.275,
    };

    #[test]
    fn clearance_ahead_beside_and_inside() {
        // Circle of radius 1 centred 10 m ahead: the bumper is at 4.6 m.
        let d = FP.circle_clearance(0.0, 0.0, 0.0, 10.0, 0.0, 1.0);
        assert!((d - 4.4).abs() < 1e-12);
        // Same, truck turned to face +Y and the circle moved accordingly.
        let d = FP.circle_clearance(0.0, 0.0, core::f64::consts::FRAC_PI_2, 0.0, 10.0, 1.0);
        assert!((d - 4.4).abs() < 1e-9);
        // Beside the truck.
        let d = FP.circle_clearance(0.0, 0.0, 0.0, 2.0, 5.0, 1.0);
        assert!((d - (5.0 - 1.275 - 1.0)).abs() < 1e-12);
        // Diagonal from the front-left corner (4.6, 1.275).
        let d = FP.circle_clearance(0.0, 0.0, 0.0, 7.6, 5.275, 1.0);
        assert!((d - 4.0).abs() < 1e-12);
        // Centre inside the rectangle: negative.
        assert!(FP.circle_clearance(0.0, 0.0, 0.0, 2.0, 0.0, 0.5) < -1.0);
    }

    #[test]
    fn wgs84_round_trip() {
        let f = LocalFrame {
            origin_lat_deg: 59.1955,
            origin_lon_deg: 17.6253,
        };
        let (lat, lon) = f.to_wgs84(120.0, -45.0);
        let (x, y) = f.to_local(lat, lon);
        assert!((x - 120.0).abs() < 1e-6 && (y + 45.0).abs() < 1e-6);
    }

    #[test]
    fn wrap() {
        assert!((wrap_angle(3.0 * core::f64::consts::PI) - core::f64::consts::PI).abs() < 1e-12);
        assert!((wrap_angle(-0.5) + 0.5).abs() < 1e-15);
    }
}
