//! Latitude/longitude to the recording's local north-east frame: the WGS-84 local
//! tangent plane at an origin.
//!
//! A fix `(lat, lon)` on the ellipsoid (height 0) is converted to Earth-centred,
//! Earth-fixed coordinates and rotated into the east-north-up axes at the origin; the
//! recording keeps `x = north`, `y = east` and drops `up`. This is exact geometry, not a
//! series: the only approximation is treating the sea surface as that plane, i.e. the
//! orthographic projection onto it. For a fix at surface distance `d` from the origin,
//! the projected distance is shorter by about `d^3 / (6 R^2)` (R ~ 6371 km): 0.004 mm
//! at 1 km, 4 mm at 10 km, 4 m at 100 km; speeds measured `d` from the origin are low by a
//! relative `d^2 / (2 R^2)` at most (1.2e-6 at 10 km). A vessel log spanning a few
//! kilometres is therefore mapped to well below GPS accuracy.
//!
//! A compass heading is measured from the *local* north at the fix, which is not the
//! frame's x axis away from the origin's meridian (meridian convergence, about
//! `-(lon - lon0) sin(lat0)` rad: 2.7e-4 rad at 1 km east at 60 deg N). [`Frame::north_angle`]
//! gives that angle exactly (the direction of the local north in the frame), and the
//! importer adds it to the heading.

/// WGS-84 semi-major axis, m.
const A: f64 = 6_378_137.0;
/// WGS-84 flattening.
const F: f64 = 1.0 / 298.257_223_563;

/// First eccentricity squared.
fn e2() -> f64 {
    F * (2.0 - F)
}

/// Earth-centred, Earth-fixed coordinates of a point on the ellipsoid, m.
fn ecef(lat: f64, lon: f64) -> [f64; 3] {
    let (sl, cl) = lat.sin_cos();
    let (so, co) = lon.sin_cos();
    // Prime-vertical radius of curvature.
    let n = A / (1.0 - e2() * sl * sl).sqrt();
    [n * cl * co, n * cl * so, n * (1.0 - e2()) * sl]
}

/// The local tangent plane at an origin.
#[derive(Clone, Copy, Debug)]
pub struct Frame {
    origin: [f64; 3],
    north: [f64; 3],
    east: [f64; 3],
}

fn dot(a: &[f64; 3], b: &[f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

/// The local north and east unit vectors (ECEF) at a latitude and longitude.
fn axes(lat: f64, lon: f64) -> ([f64; 3], [f64; 3]) {
    let (sl, cl) = lat.sin_cos();
    let (so, co) = lon.sin_cos();
    ([-sl * co, -sl * so, cl], [-so, co, 0.0])
}

impl Frame {
    /// The frame at `(lat0, lon0)`, rad.
    pub fn new(lat0: f64, lon0: f64) -> Frame {
        let (north, east) = axes(lat0, lon0);
        Frame { origin: ecef(lat0, lon0), north, east }
    }

    /// `[north, east]` of a fix, m.
    pub fn north_east(&self, lat: f64, lon: f64) -> [f64; 2] {
        let p = ecef(lat, lon);
        let d = [p[0] - self.origin[0], p[1] - self.origin[1], p[2] - self.origin[2]];
        [dot(&self.north, &d), dot(&self.east, &d)]
    }

    /// The angle (rad) of the local north at a fix in the frame, measured from the frame's
    /// x (north) axis towards y (east): add it to a compass heading there to get psi.
    pub fn north_angle(&self, lat: f64, lon: f64) -> f64 {
        let (north_here, _) = axes(lat, lon);
        dot(&self.east, &north_here).atan2(dot(&self.north, &north_here))
    }
}
