//! Imports raw logs generated from a known trajectory, written in awkward units
//! (latitude/longitude degrees, ISO-8601 stamps with jitter, knots, compass degrees,
//! rpm and percent through propeller maps, a duplicate row, a gap), and compares the
//! recording with the truth within the error bounds the crate documents.
//!
//! The truth is analytic: positions, heading and their derivatives in closed form, the
//! body velocities from them by the rotation `nu = R(psi)^T eta_dot`. Latitude and
//! longitude are made from north/east by an independent inverse (the point on the
//! ellipsoid above the tangent plane, found by iterating the textbook ECEF-to-geodetic
//! latitude solution), not by the importer's forward formula.

use log_import::{import, Map};
use std::f64::consts::PI;

// ---- the truth -------------------------------------------------------------------

/// Position, heading and their first two derivatives: `[x, y, psi]`, `[x', y', psi']`,
/// `[x'', y'', psi'']`, with bounds on the second and third derivatives below.
fn truth(t: f64) -> ([f64; 3], [f64; 3]) {
    let x = 40.0 * (0.05 * t).sin() + 0.5 * t;
    let y = 30.0 * (1.0 - (0.04 * t).cos()) + 0.8 * t;
    // Starts just below pi, so the wrapped heading crosses +-pi at once and then often.
    let psi = 3.0 + 0.15 * t + 0.3 * (0.1 * t).sin();
    let xd = 2.0 * (0.05 * t).cos() + 0.5;
    let yd = 1.2 * (0.04 * t).sin() + 0.8;
    let psid = 0.15 + 0.03 * (0.1 * t).cos();
    ([x, y, psi], [xd, yd, psid])
}

/// Bounds of |x''| + |y''| and |x'''| + |y'''| over all t, and of |psi''|.
const M2_XY: f64 = 40.0 * 0.05 * 0.05 + 30.0 * 0.04 * 0.04;
const M3_XY: f64 = 40.0 * 0.05 * 0.05 * 0.05 + 30.0 * 0.04 * 0.04 * 0.04;
const M2_PSI: f64 = 0.3 * 0.1 * 0.1;

/// `[u, v, r]` from the truth.
fn body(t: f64) -> [f64; 3] {
    let ([_, _, psi], [xd, yd, psid]) = truth(t);
    let (s, c) = psi.sin_cos();
    [c * xd + s * yd, -s * xd + c * yd, psid]
}

/// The commanded thrust of thruster `k`, N: a new level every 1.7 s (not aligned with
/// the log's rows), from a fixed pseudo-random sequence.
fn thrust(k: usize, t: f64) -> f64 {
    let step = (t / 1.7).floor() as u64;
    [12.0, 5.5, 5.0][k] * (2.0 * uniform(1_000_000 * (k as u64 + 1) + step) - 1.0)
}

// ---- an independent inverse: local tangent plane -> latitude/longitude ----------------

const A: f64 = 6_378_137.0;
const F: f64 = 1.0 / 298.257_223_563;

fn e2() -> f64 {
    F * (2.0 - F)
}

fn ecef(lat: f64, lon: f64, h: f64) -> [f64; 3] {
    let n = A / (1.0 - e2() * lat.sin().powi(2)).sqrt();
    [(n + h) * lat.cos() * lon.cos(), (n + h) * lat.cos() * lon.sin(), (n * (1.0 - e2()) + h) * lat.sin()]
}

/// ECEF to geodetic by the fixed-point iteration on latitude (Heiskanen & Moritz).
fn geodetic(p: [f64; 3]) -> (f64, f64, f64) {
    let lon = p[1].atan2(p[0]);
    let r = p[0].hypot(p[1]);
    let mut lat = p[2].atan2(r * (1.0 - e2()));
    let mut h = 0.0;
    for _ in 0..20 {
        let n = A / (1.0 - e2() * lat.sin().powi(2)).sqrt();
        h = r / lat.cos() - n;
        lat = p[2].atan2(r * (1.0 - e2() * n / (n + h)));
    }
    (lat, lon, h)
}

/// The latitude and longitude (degrees) of the ellipsoid point whose projection on the
/// tangent plane at `(lat0, lon0)` (degrees) is `north`, `east` metres.
fn lat_lon(lat0: f64, lon0: f64, north: f64, east: f64) -> (f64, f64) {
    let (p0, q0) = (lat0.to_radians(), lon0.to_radians());
    let o = ecef(p0, q0, 0.0);
    let nv = [-p0.sin() * q0.cos(), -p0.sin() * q0.sin(), p0.cos()];
    let ev = [-q0.sin(), q0.cos(), 0.0];
    let uv = [p0.cos() * q0.cos(), p0.cos() * q0.sin(), p0.sin()];
    // Move along the origin's up axis until the point's height is zero.
    let mut up = 0.0;
    let mut point = o;
    for _ in 0..20 {
        point = std::array::from_fn(|i| o[i] + north * nv[i] + east * ev[i] + up * uv[i]);
        let (_, _, h) = geodetic(point);
        up -= h;
    }
    let (lat, lon, _) = geodetic(point);
    (lat.to_degrees(), lon.to_degrees())
}

// ---- the raw log ----------------------------------------------------------------------

const LAT0: f64 = 63.4389;
const LON0: f64 = 10.3987;

/// SplitMix64's output for `i`, as a uniform number in [0, 1).
fn uniform(i: u64) -> f64 {
    let mut z = i.wrapping_add(1).wrapping_mul(0x9e37_79b9_7f4a_7c15);
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^= z >> 31;
    (z >> 11) as f64 / (1u64 << 53) as f64
}

/// A deterministic jitter in [-1, 1].
fn jitter(i: u64) -> f64 {
    2.0 * uniform(i) - 1.0
}

/// The raw log's row times, ms after the first: a nominal 0.1 s with +-30 ms jitter,
/// without the rows from 50 s to 55 s (a gap), over 120 s.
fn row_times() -> Vec<i64> {
    (0..1200)
        .map(|i| (i as f64 * 100.0 + if i == 0 { 0.0 } else { 30.0 * jitter(i) }).round() as i64)
        .filter(|&ms| !(50_000..55_000).contains(&ms))
        .collect()
}

/// `percent = table^-1(thrust)` for the bow thruster's table below.
fn percent_for(f: f64) -> f64 {
    if f >= 0.0 {
        f / 9.5 * 100.0
    } else {
        f / 6.0 * 100.0
    }
}

/// An ISO-8601 stamp `ms` after 2026-06-01T10:00:00+02:00, written by hand.
fn stamp(ms: i64) -> String {
    let (s, frac) = (ms.div_euclid(1000), ms.rem_euclid(1000));
    let (h, m, sec) = (10 + s / 3600, (s / 60) % 60, s % 60);
    format!("2026-06-01T{h:02}:{m:02}:{sec:02}.{frac:03}+02:00")
}

/// The log: `with_velocity` adds surge (kn), sway (km/h) and yaw rate (deg/s) columns.
fn raw_log(with_velocity: bool) -> String {
    let mut out = String::from("stamp,lat,lon,hdg,stw,sway,rot,rpm_port,bow_pct,stern_kN,note\n");
    let kf = 2.0e-4;
    let kr = 1.2e-4;
    let mut previous = None;
    for ms in row_times() {
        let t = ms as f64 / 1000.0;
        let ([x, y, psi], _) = truth(t);
        let (lat, lon) = lat_lon(LAT0, LON0, x, y);
        // The compass heading is from the local north, which is turned from the frame's
        // x axis by the meridian convergence, to first order -(lon - lon0) sin(lat0).
        let convergence = -(lon - LON0).to_radians() * LAT0.to_radians().sin();
        let compass = (psi - convergence).to_degrees().rem_euclid(360.0);
        let [u, v, r] = body(t);
        let f0 = thrust(0, t);
        let rpm = if f0 >= 0.0 { (f0 / kf).sqrt() } else { -(-f0 / kr).sqrt() };
        // Without velocities the three columns are there but empty.
        let vel = if with_velocity {
            format!("{:.9},{:.9},{:.9}", u / (1852.0 / 3600.0), v * 3.6, r.to_degrees())
        } else {
            ",,".to_string()
        };
        let row = format!(
            "{},{lat:.12},{lon:.12},{compass:.9},{vel},{rpm:.9},{:.9},{:.12},\"free, text\"\n",
            stamp(ms),
            percent_for(thrust(1, t)),
            thrust(2, t) / 1000.0
        );
        out.push_str(&row);
        // One duplicated stamp (a logger writing the same time twice): dropped.
        if previous.is_none() && ms > 20_000 {
            out.push_str(&row);
            previous = Some(ms);
        }
    }
    out
}

fn map(with_velocity: bool, dt: &str) -> Map {
    let velocity = if with_velocity {
        r#"
[velocity]
u = { column = "stw", unit = "kn" }
v = { column = "sway", unit = "km/h" }
r = { column = "rot", unit = "deg/s" }
"#
    } else {
        ""
    };
    let src = format!(
        r#"
[time]
column = "stamp"
unit = "iso8601"
{dt}
[position]
latitude = {{ column = "lat", unit = "deg" }}
longitude = {{ column = "lon", unit = "deg" }}
origin = {{ latitude = {LAT0}, longitude = {LON0} }}

[heading]
column = "hdg"
unit = "deg"
{velocity}
[[thruster]]
column = "rpm_port"
unit = "rpm"
quadratic = {{ forward = 2.0e-4, reverse = 1.2e-4 }}

[[thruster]]
column = "bow_pct"
unit = "percent"
table = [[-100.0, -6.0], [0.0, 0.0], [100.0, 9.5]]

[[thruster]]
column = "stern_kN"
unit = "kN"
"#
    );
    Map::parse(&src, "map.toml").unwrap_or_else(|e| panic!("{e}"))
}

/// The largest raw step (for the interpolation bound), s.
fn largest_step() -> f64 {
    row_times().windows(2).map(|w| (w[1] - w[0]) as f64 / 1000.0).filter(|&s| s < 1.0).fold(0.0, f64::max)
}

/// max |f''| over the log's 120 s, by second differences on a 1 ms grid, with 10 % margin.
fn second_derivative_bound(f: impl Fn(f64) -> f64) -> f64 {
    let d = 1e-3;
    let worst = (1..120_000)
        .map(|i| {
            let t = i as f64 * d;
            ((f(t + d) - 2.0 * f(t) + f(t - d)) / (d * d)).abs()
        })
        .fold(0.0, f64::max);
    1.1 * worst
}

fn angle_error(a: f64, b: f64) -> f64 {
    let d = (a - b).rem_euclid(2.0 * PI);
    d.min(2.0 * PI - d)
}

/// The last row time (s) at or before `t`: what a zero-order hold gives.
fn held_time(t: f64) -> f64 {
    row_times().into_iter().map(|ms| ms as f64 / 1000.0).filter(|&r| r <= t + 1e-9).fold(f64::NAN, f64::max)
}

#[test]
fn logged_velocities_match_the_truth() {
    let log = raw_log(true);
    let out = import(&map(true, "[resample]\ndt = 0.1\n"), log.as_bytes(), "raw.csv").unwrap_or_else(|e| panic!("{e}"));
    let s = &out.summary;
    assert_eq!(s.segments.len(), 2, "{s}");
    assert_eq!(s.not_increasing.count, 1, "{s}");
    assert_eq!(s.rows_read, row_times().len() + 1);
    assert!(s.derived.is_empty());
    // The gap is 50-55 s (plus the jitter around it); both segments stay out of it.
    let [a, b] = [&out.recordings[0], &out.recordings[1]];
    assert!(a.samples[0].t.abs() < 1e-9 && a.samples.last().unwrap().t < 50.0, "{s}");
    assert!(b.samples[0].t > 54.9 && b.samples.last().unwrap().t <= 119.9 + 0.05, "{s}");
    assert!(a.duration() > 49.5 && b.duration() > 64.5, "{s}");

    // Linear interpolation error bound h^2/8 max|f''| with the largest raw step h.
    let h = largest_step();
    assert!(h <= 0.16, "{h}");
    let eps_xy = h * h / 8.0 * M2_XY;
    let eps_psi = h * h / 8.0 * M2_PSI;
    let mut worst = [0.0f64; 6];
    for rec in [a, b] {
        assert_eq!(rec.nu(), 3);
        assert!((rec.dt - 0.1).abs() < 1e-12);
        for sample in &rec.samples {
            let t = sample.t;
            let ([x, y, psi], _) = truth(t);
            let nu = body(t);
            let q = sample.q;
            let errors = [
                (q[0] - x).abs(),
                (q[1] - y).abs(),
                angle_error(q[2], psi),
                (q[3] - nu[0]).abs(),
                (q[4] - nu[1]).abs(),
                (q[5] - nu[2]).abs(),
            ];
            for (w, e) in worst.iter_mut().zip(errors) {
                *w = w.max(e);
            }
            assert!(q[2] > -PI && q[2] <= PI, "psi {} not wrapped", q[2]);
            // Commands: held from the last row at or before t.
            let tr = held_time(t);
            for k in 0..3 {
                let expected = thrust(k, tr);
                assert!(
                    (sample.f[k] - expected).abs() < 1e-6 * (1.0 + expected.abs()),
                    "f{} at {t}: {} vs {expected}",
                    k + 1,
                    sample.f[k]
                );
            }
        }
    }
    // 1e-6 m of slack for the 12 printed decimals of a degree (0.1 mm / 1e-7 deg).
    assert!(worst[0] <= eps_xy + 1e-4 && worst[1] <= eps_xy + 1e-4, "position {worst:?} vs bound {eps_xy}");
    assert!(worst[2] <= eps_psi + 1e-6, "heading {} vs bound {eps_psi}", worst[2]);
    // u, v, r: the same bound with their own second derivatives (bounded numerically),
    // plus the 9 printed decimals.
    for (i, w) in worst[3..].iter().enumerate() {
        let bound = h * h / 8.0 * second_derivative_bound(|t| body(t)[i]) + 1e-8;
        assert!(*w <= bound, "{} error {w} > {bound}", ["u", "v", "r"][i]);
    }
    eprintln!("worst errors (x, y, psi, u, v, r): {worst:?}; bounds {eps_xy:.2e} m, {eps_psi:.2e} rad");
}

#[test]
fn derived_velocities_match_the_truth() {
    let log = raw_log(false);
    // dt from the log's median step (about 0.1 s).
    let out = import(&map(false, ""), log.as_bytes(), "raw.csv").unwrap_or_else(|e| panic!("{e}"));
    let s = &out.summary;
    assert!(s.dt_is_median && (s.dt - 0.1).abs() < 0.01, "{s}");
    assert_eq!(s.derived, vec!["u", "v", "r"]);
    assert_eq!(s.segments.len(), 2, "{s}");
    let dt = s.dt;
    let h = largest_step();
    let eps = h * h / 8.0 * M2_XY;
    // Central difference of the interpolant: dt^2/6 |x'''| truncation + eps/dt from the
    // interpolation error; the one-sided ends: dt^2/3 |x'''| + 4 eps/dt. The heading's
    // error turns the velocity by at most eps_psi: add speed * eps_psi.
    let eps_psi = h * h / 8.0 * M2_PSI;
    let interior = dt * dt / 6.0 * M3_XY + eps / dt + 3.0 * eps_psi;
    let ends = dt * dt / 3.0 * M3_XY + 4.0 * eps / dt + 3.0 * eps_psi;
    let r_interior = dt * dt / 6.0 * 0.003 + eps_psi / dt;
    let r_ends = dt * dt / 3.0 * 0.003 + 4.0 * eps_psi / dt;
    let mut worst = [0.0f64; 3];
    for rec in &out.recordings {
        let n = rec.samples.len();
        for (k, sample) in rec.samples.iter().enumerate() {
            let nu = body(sample.t);
            let end = k == 0 || k == n - 1;
            let (bound, r_bound) = if end { (ends, r_ends) } else { (interior, r_interior) };
            let (eu, ev, er) = ((sample.q[3] - nu[0]).abs(), (sample.q[4] - nu[1]).abs(), (sample.q[5] - nu[2]).abs());
            assert!(eu <= bound && ev <= bound, "t = {}: u, v errors {eu}, {ev} > {bound}", sample.t);
            assert!(er <= r_bound, "t = {}: r error {er} > {r_bound}", sample.t);
            if !end {
                worst = [worst[0].max(eu), worst[1].max(ev), worst[2].max(er)];
            }
        }
    }
    eprintln!("derived velocity errors (interior u, v, r): {worst:?}; bounds {interior:.2e}, {r_interior:.2e}");
}

#[test]
fn segment_selection_and_the_gap_threshold() {
    let log = raw_log(true);
    // A max_gap above the 5 s hole joins the two halves into one segment.
    let out = import(&map(true, "[resample]\ndt = 0.1\nmax_gap = 6.0\n"), log.as_bytes(), "raw.csv").unwrap();
    assert_eq!(out.summary.segments.len(), 1, "{}", out.summary);
    assert_eq!(out.summary.outside, 0);
    // At the default (3 dt), the rows inside the hole's edges are the only ones dropped.
    let out = import(&map(true, "[resample]\ndt = 0.1\n"), log.as_bytes(), "raw.csv").unwrap();
    assert!(out.summary.outside <= 2, "{}", out.summary);
}

#[test]
fn meridian_arc_and_convergence_against_geodesy() {
    // A fix 10 km north of the origin on its meridian: the plane's north is the
    // meridian arc (integrated numerically from the meridian radius of curvature)
    // shortened by the projection, about d^3 / (6 R^2).
    let (lat0, lon0) = (59.0f64, 5.0f64);
    let d_lat = 0.09f64; // degrees, about 10 km
    let m = |phi: f64| A * (1.0 - e2()) / (1.0 - e2() * phi.sin().powi(2)).powf(1.5);
    let (p0, p1) = (lat0.to_radians(), (lat0 + d_lat).to_radians());
    let steps = 1000;
    let hstep = (p1 - p0) / steps as f64;
    let arc: f64 = (0..=steps)
        .map(|i| {
            let w = if i == 0 || i == steps {
                1.0
            } else if i % 2 == 1 {
                4.0
            } else {
                2.0
            };
            w * m(p0 + i as f64 * hstep)
        })
        .sum::<f64>()
        * hstep
        / 3.0;
    let frame = log_import::geo::Frame::new(p0, lon0.to_radians());
    let [north, east] = frame.north_east(p1, lon0.to_radians());
    let shrink = arc.powi(3) / (6.0 * 6.37e6f64.powi(2));
    assert!(east.abs() < 1e-6, "{east}");
    assert!(north < arc && (arc - north) < 1.5 * shrink, "arc {arc}, north {north}, bound {shrink}");
    assert!(arc - north < 5e-3, "{}", arc - north);

    // 20 km east at 60 deg N: the local north is turned by about -(dlon) sin(lat0).
    let (lat0, d_lon) = (60.0f64.to_radians(), 0.36f64.to_radians());
    let frame = log_import::geo::Frame::new(lat0, 0.0);
    let gamma = frame.north_angle(lat0, d_lon);
    let first_order = -d_lon * lat0.sin();
    assert!((gamma - first_order).abs() < 1e-3 * first_order.abs(), "{gamma} vs {first_order}");
}

#[test]
fn an_enu_log_with_flu_body_axes_maps_to_the_same_states() {
    // ROS REP 103: x east, y north, yaw from east counterclockwise, body y to port and
    // z up, so sway and yaw rate change sign. The map undoes each, as the docs say.
    let mut log = String::from("sec,px,py,yaw,vx,vy,wz,cmd\n");
    for k in 0..200 {
        let t = k as f64 * 0.1;
        let ([x, y, psi], _) = truth(t);
        let [u, v, r] = body(t);
        log.push_str(&format!("{t:?},{y:?},{x:?},{:?},{u:?},{:?},{:?},1.5\n", PI / 2.0 - psi, -v, -r));
    }
    let src = r#"
[time]
column = "sec"
unit = "s"

[position]
north = { column = "py", unit = "m" }
east = { column = "px", unit = "m" }

[heading]
column = "yaw"
unit = "rad"
convention = "enu"

[velocity]
u = { column = "vx", unit = "m/s" }
v = { column = "vy", unit = "m/s", scale = -1.0 }
r = { column = "wz", unit = "rad/s", scale = -1.0 }

[[thruster]]
column = "cmd"
unit = "N"
"#;
    let map = Map::parse(src, "enu.toml").unwrap_or_else(|e| panic!("{e}"));
    let out = import(&map, log.as_bytes(), "enu.csv").unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(out.recordings.len(), 1);
    for s in &out.recordings[0].samples {
        let ([x, y, psi], _) = truth(s.t);
        let [u, v, r] = body(s.t);
        let q = s.q;
        assert!((q[0] - x).abs() < 1e-9 && (q[1] - y).abs() < 1e-9, "{s:?}");
        assert!(angle_error(q[2], psi) < 1e-9, "{s:?}");
        assert!((q[3] - u).abs() < 1e-9 && (q[4] - v).abs() < 1e-9 && (q[5] - r).abs() < 1e-9, "{s:?}");
    }
}
