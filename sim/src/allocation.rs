//! Thruster allocation for any layout: the 3 x K matrix `B` of `tau = B f`
//! (rows surge force X, sway force Y, yaw moment N; one column per thruster),
//! built from thruster positions and angles, and its Moore-Penrose
//! pseudo-inverse `B^+` for full-rank and underactuated layouts alike.
//!
//! `B^+ tau` is the least-squares allocation: of the commands whose force
//! `B f` is closest to `tau`, the one of least norm. For a layout that spans
//! surge, sway and yaw (rank 3) it delivers `tau` exactly and equals
//! `B' (B B')^-1`, computed here in that form (by cofactors) so that the
//! paper's four thrusters allocate bit for bit as they always have. For a
//! layout of lower rank, such as a twin-propeller catamaran with no sway force,
//! `B B'` is singular: the component of `tau` outside the span of `B` cannot be
//! delivered and is dropped, through an eigen-decomposition of `B B'` (cyclic
//! Jacobi, 3 x 3) that inverts only the directions `B` reaches.
//!
//! Written here rather than taken from nalgebra on purpose: the truth crate
//! depends on no linear-algebra crate the model side uses, and 3 x 3 is small.

/// A thrust matrix: rows X, Y, N, each of length K (the thruster count).
pub type ThrustMatrix = [Vec<f64>; 3];

/// The column of `B` of one thruster at `(x, y)` (body frame, m; x forward,
/// y starboard) pushing along the fixed angle `angle_deg` (degrees from the x
/// axis towards y): `[cos a, sin a, x sin a - y cos a]`, the force and its
/// moment `N = x Y - y X` about the origin.
///
/// Multiples of 90 degrees give exact zeros and ones (`cos 90 deg` in floating
/// point is `6e-17`, not 0), so a layout written with right angles gives the
/// same matrix, bit for bit, as one written as numbers.
pub fn layout_column(x: f64, y: f64, angle_deg: f64) -> [f64; 3] {
    let quarter = angle_deg / 90.0;
    let (s, c) = if quarter == quarter.round() && quarter.abs() < 1e15 {
        match (quarter as i64).rem_euclid(4) {
            0 => (0.0, 1.0),
            1 => (1.0, 0.0),
            2 => (0.0, -1.0),
            _ => (-1.0, 0.0),
        }
    } else {
        angle_deg.to_radians().sin_cos()
    };
    [c, s, x * s - y * c]
}

/// `B` of a layout of thrusters `(x, y, angle_deg)`, one column each ([`layout_column`]).
pub fn layout_matrix(thrusters: &[(f64, f64, f64)]) -> ThrustMatrix {
    let columns: Vec<[f64; 3]> = thrusters.iter().map(|&(x, y, a)| layout_column(x, y, a)).collect();
    std::array::from_fn(|i| columns.iter().map(|c| c[i]).collect())
}

/// `B B'` (3 x 3, symmetric).
fn gram(b: &ThrustMatrix) -> [[f64; 3]; 3] {
    let k = b[0].len();
    let mut g = [[0.0; 3]; 3];
    for i in 0..3 {
        for j in 0..3 {
            g[i][j] = (0..k).map(|c| b[i][c] * b[j][c]).sum();
        }
    }
    g
}

/// Eigenvalues and eigenvectors of a symmetric 3 x 3 matrix by cyclic Jacobi
/// rotations: `(lambda, v)` with `a = sum_i lambda_i v_i v_i'`, `v[i]` the i-th
/// eigenvector (unit length, mutually orthogonal).
pub fn symmetric_eigen3(a: &[[f64; 3]; 3]) -> ([f64; 3], [[f64; 3]; 3]) {
    let mut m = *a;
    // Columns of `v` are the eigenvectors while rotating; transposed on return.
    let mut v = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
    for _sweep in 0..64 {
        let off: f64 = m[0][1] * m[0][1] + m[0][2] * m[0][2] + m[1][2] * m[1][2];
        let scale: f64 = (0..3).map(|i| m[i][i] * m[i][i]).sum::<f64>() + 2.0 * off;
        if off <= 1e-34 * scale || off == 0.0 {
            break;
        }
        for (p, q) in [(0, 1), (0, 2), (1, 2)] {
            if m[p][q] == 0.0 {
                continue;
            }
            // The rotation that zeroes m[p][q] (Golub and Van Loan's symmetric Schur step).
            let theta = (m[q][q] - m[p][p]) / (2.0 * m[p][q]);
            let t = theta.signum() / (theta.abs() + (theta * theta + 1.0).sqrt());
            let c = 1.0 / (t * t + 1.0).sqrt();
            let s = t * c;
            for k in 0..3 {
                let (mkp, mkq) = (m[k][p], m[k][q]);
                m[k][p] = c * mkp - s * mkq;
                m[k][q] = s * mkp + c * mkq;
            }
            for k in 0..3 {
                let (mpk, mqk) = (m[p][k], m[q][k]);
                m[p][k] = c * mpk - s * mqk;
                m[q][k] = s * mpk + c * mqk;
            }
            for k in 0..3 {
                let (vkp, vkq) = (v[k][p], v[k][q]);
                v[k][p] = c * vkp - s * vkq;
                v[k][q] = s * vkp + c * vkq;
            }
        }
    }
    let lambda = [m[0][0], m[1][1], m[2][2]];
    let vectors = std::array::from_fn(|i| std::array::from_fn(|k| v[k][i]));
    (lambda, vectors)
}

/// The relative size below which a singular value of `B` counts as zero.
///
/// The singular values come from the eigenvalues of `B B'`, whose rounding
/// error is about `1e-16` of the largest: a singular value a rank-deficient
/// `B` should have as zero comes out near `1e-8` of the largest. `1e-6` keeps
/// a margin above that and is far below anything a real layout has (a
/// thruster layout with directions `1e-6` apart is as good as singular).
const RANK_TOLERANCE: f64 = 1e-6;

/// The directions of force space `B` reaches: the eigenpairs of `B B'` whose
/// singular value `sqrt(lambda)` is above [`RANK_TOLERANCE`] times the largest.
fn reached(b: &ThrustMatrix) -> Vec<(f64, [f64; 3])> {
    let (lambda, v) = symmetric_eigen3(&gram(b));
    let largest = lambda.iter().fold(0.0f64, |m, &l| m.max(l));
    (0..3)
        .filter(|&i| largest > 0.0 && lambda[i] > RANK_TOLERANCE * RANK_TOLERANCE * largest)
        .map(|i| (lambda[i], v[i]))
        .collect()
}

/// The rank of `B` (0 to 3): how many of surge, sway and yaw (in some
/// combination) the layout can push independently.
pub fn rank(b: &ThrustMatrix) -> usize {
    reached(b).len()
}

/// The Moore-Penrose pseudo-inverse of `B`, K rows of 3: `B^+ = B' (B B')^+`.
/// Full rank: `B' (B B')^-1` by cofactors (the paper's form, bit for bit); lower
/// rank: the inverse of `B B'` on the directions `B` reaches only (module docs).
pub fn pseudo_inverse(b: &ThrustMatrix) -> Vec<[f64; 3]> {
    let k = b[0].len();
    let inv = gram_pseudo_inverse(b);
    (0..k).map(|c| std::array::from_fn(|j| (0..3).map(|i| b[i][c] * inv[i][j]).sum())).collect()
}

/// `(B B')^+`: the cofactor inverse when `B` has rank 3, else the inverse on
/// the reached directions.
fn gram_pseudo_inverse(b: &ThrustMatrix) -> [[f64; 3]; 3] {
    let parts = reached(b);
    if parts.len() == 3 {
        if let Some(inv) = crate::vessel::inverse3(&gram(b)) {
            return inv;
        }
    }
    let mut inv = [[0.0; 3]; 3];
    for (lambda, v) in parts {
        for i in 0..3 {
            for j in 0..3 {
                inv[i][j] += v[i] * v[j] / lambda;
            }
        }
    }
    inv
}

/// The least-squares allocation `f = B^+ tau` (K numbers), computed as
/// `B' ((B B')^+ tau)` as the paper's feedforward always was.
pub fn allocate(b: &ThrustMatrix, tau: &[f64; 3]) -> Vec<f64> {
    let k = b[0].len();
    let inv = gram_pseudo_inverse(b);
    let w: Vec<f64> = (0..3).map(|i| (0..3).map(|j| inv[i][j] * tau[j]).sum()).collect();
    (0..k).map(|c| (0..3).map(|i| b[i][c] * w[i]).sum()).collect()
}

/// The projector onto the null space of `B`, `P = I - B^+ B` (K x K, row-major
/// rows): commands `P z` change no force (`B P z = 0`), so a dither through it
/// moves the thrusters independently without moving the vessel (only where
/// K > rank; otherwise `P = 0`).
pub fn null_space_projector(b: &ThrustMatrix) -> Vec<Vec<f64>> {
    let k = b[0].len();
    let pinv = pseudo_inverse(b);
    (0..k)
        .map(|r| {
            (0..k)
                .map(|c| {
                    let pb: f64 = (0..3).map(|i| pinv[r][i] * b[i][c]).sum();
                    if r == c {
                        1.0 - pb
                    } else {
                        -pb
                    }
                })
                .collect()
        })
        .collect()
}

/// Whether `B` can push sideways on its own: a pure sway force is within its
/// span. False for a twin-propeller boat or any layout of parallel fore-aft
/// thrusters, which must turn to move sideways.
pub fn has_sway_authority(b: &ThrustMatrix) -> bool {
    let f = allocate(b, &[0.0, 1.0, 0.0]);
    let k = b[0].len();
    let delivered: Vec<f64> = (0..3).map(|i| (0..k).map(|c| b[i][c] * f[c]).sum()).collect();
    (delivered[0].powi(2) + (delivered[1] - 1.0).powi(2) + delivered[2].powi(2)).sqrt() < 1e-6
}
