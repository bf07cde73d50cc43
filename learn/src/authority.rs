//! How much of the model's thrust authority a trained residual takes away.
//!
//! The controller holds the residual's window at its measured value over the
//! horizon, so the only way the plan's thrust acts through the net is the
//! newest sample's thrust features. A net whose gain there is close to `-M^-1 B`
//! cancels the model's thrust gain: in the plan no command then moves the
//! vessel, and the closed loop degrades (measured on a survey boat with a
//! 0.2 s thruster lag the spec did not carry: twice the plain MPC's error).
//! This is what a thruster lag left out of the spec teaches a net, because a
//! command hardly acts within the period it is given. [`cancelled_thrust_gain`]
//! measures it on the training data, so `asv train` can say so.

use runtime::WeightsFile;

/// The fraction of the model's thrust gain `G = M^-1 B` (acceleration per
/// newton, one column per thruster) that the net's own gain `J = d eps / d f`
/// with respect to the newest sample's thrusts cancels, averaged over `rows`
/// (each a raw network input of `weights.layout.inputs()` numbers):
/// `-<J, G> / <G, G>` over the net's output axes, by central differences of
/// [`WeightsFile::forward`]. 0: the net leaves the thrust gain alone; 1: it
/// cancels it. `None` when the net sees no newest thrust (`thrust_columns`
/// empty), the gain is zero on its outputs, or `rows` is empty.
///
/// `gain[axis][k]` is `G` for the axes surge, sway, yaw; `thrust_columns[k]`
/// is thruster `k`'s column in the input (the newest sample's `f_k`).
pub fn cancelled_thrust_gain(
    weights: &WeightsFile,
    gain: &[Vec<f64>; 3],
    thrust_columns: &[usize],
    rows: &[&[f64]],
) -> Option<f64> {
    let axes: Vec<usize> = weights
        .layout
        .outputs
        .iter()
        .map(|o| match o.as_str() {
            "surge" => 0,
            "sway" => 1,
            _ => 2,
        })
        .collect();
    let gg: f64 =
        axes.iter().map(|&a| thrust_columns.iter().enumerate().map(|(k, _)| gain[a][k].powi(2)).sum::<f64>()).sum();
    if thrust_columns.is_empty() || rows.is_empty() || gg <= 0.0 {
        return None;
    }
    let mut jg = 0.0;
    for row in rows {
        let mut x = row.to_vec();
        for (k, &c) in thrust_columns.iter().enumerate() {
            // A step of 10 uN (relative for large thrusts): the truncation error of
            // the central difference, about h^2 times the third derivative, stays
            // near 1e-10 of the gain, the rounding near 1e-11.
            let h = 1e-5 * x[c].abs().max(1.0);
            let v = x[c];
            x[c] = v + h;
            let plus = weights.forward(&x);
            x[c] = v - h;
            let minus = weights.forward(&x);
            x[c] = v;
            for (o, &a) in axes.iter().enumerate() {
                jg += (plus[o] - minus[o]) / (2.0 * h) * gain[a][k];
            }
        }
    }
    Some(-jg / (rows.len() as f64 * gg))
}

/// The model's thrust gain `M^-1 B` of `spec` (acceleration per newton; rows
/// surge, sway, yaw, one column per thruster). `None` for a singular mass matrix.
pub fn thrust_gain(spec: &codegen::Spec) -> Option<[Vec<f64>; 3]> {
    let inv = codegen::numerics::try_inverse3(&spec.mass)?;
    let k = spec.thrust_matrix[0].len();
    Some(std::array::from_fn(|i| (0..k).map(|c| (0..3).map(|j| inv[i][j] * spec.thrust_matrix[j][c]).sum()).collect()))
}

/// [`cancelled_thrust_gain`] of `weights` for `spec`'s model on up to
/// `max_rows` of `ds`'s network inputs, evenly spaced: the thrusters whose
/// `f_k` the newest sample feeds the net (`None` when there is none).
pub fn cancelled_on_dataset(
    weights: &WeightsFile,
    spec: &codegen::Spec,
    ds: &crate::Dataset,
    max_rows: usize,
) -> Option<f64> {
    let gain = thrust_gain(spec)?;
    let l = &weights.layout;
    let (thrusters, columns): (Vec<usize>, Vec<usize>) = (0..gain[0].len())
        .filter_map(|k| {
            let name = format!("f{}", k + 1);
            let seen = l.newest.iter().any(|f| *f == name);
            l.features.iter().position(|f| *f == name).filter(|_| seen).map(|c| (k, c))
        })
        .unzip();
    let sub: [Vec<f64>; 3] = std::array::from_fn(|a| thrusters.iter().map(|&k| gain[a][k]).collect());
    let ni = l.inputs();
    let n = if ni == 0 { 0 } else { ds.inputs.len() / ni };
    let step = (n / max_rows.max(1)).max(1);
    let rows: Vec<&[f64]> = (0..n).step_by(step).take(max_rows).map(|r| &ds.inputs[r * ni..(r + 1) * ni]).collect();
    cancelled_thrust_gain(weights, &sub, &columns, &rows)
}

#[cfg(test)]
mod tests {
    use super::*;
    use runtime::weights::Layer;
    use runtime::ResidualLayout;
    use std::collections::BTreeMap;

    /// A net `eps_surge = b tanh(a f1 + c)`, `eps_yaw = 0`, one hidden unit,
    /// against the analytic gain `a b (1 - tanh^2(a f1 + c))` at random points.
    #[test]
    fn the_cancelled_fraction_is_the_analytic_projection() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand::rngs::StdRng::seed_from_u64(7);
        let layout = ResidualLayout {
            features: vec!["u".into(), "f1".into()],
            history: 0,
            dt: 0.1,
            hidden: vec![1],
            outputs: vec!["surge".into(), "yaw".into()],
            newest: vec!["u".into(), "f1".into()],
        };
        for _ in 0..20 {
            let (a, b, c) = (rng.random_range(-2.0..2.0), rng.random_range(-0.5..0.5), rng.random_range(-1.0..1.0));
            let w = WeightsFile {
                layout: layout.clone(),
                layers: vec![
                    Layer { n_in: 2, n_out: 1, w: vec![0.3, a], b: vec![c] },
                    Layer { n_in: 1, n_out: 2, w: vec![b, 0.0], b: vec![0.0, 0.0] },
                ],
                normalization: None,
                extra: BTreeMap::new(),
            };
            let gain = [vec![rng.random_range(0.01..0.1)], vec![0.0], vec![rng.random_range(-0.2..0.2)]];
            let points: Vec<[f64; 2]> =
                (0..5).map(|_| [rng.random_range(-1.0..1.0), rng.random_range(-3.0..3.0)]).collect();
            let rows: Vec<&[f64]> = points.iter().map(|p| &p[..]).collect();
            let got = cancelled_thrust_gain(&w, &gain, &[1], &rows).unwrap();
            let mean_j: f64 = points
                .iter()
                .map(|p| {
                    let t = (0.3 * p[0] + a * p[1] + c).tanh();
                    a * b * (1.0 - t * t)
                })
                .sum::<f64>()
                / 5.0;
            // Surge and yaw are the net's outputs; only surge has a gain from the net.
            let want = -mean_j * gain[0][0] / (gain[0][0].powi(2) + gain[2][0].powi(2));
            assert!((got - want).abs() <= 1e-7 * want.abs().max(1e-3), "{got} against {want}");
        }
    }

    #[test]
    fn no_thrust_column_or_no_rows_gives_none() {
        let layout = ResidualLayout {
            features: vec!["u".into()],
            history: 0,
            dt: 0.1,
            hidden: vec![1],
            outputs: vec!["surge".into()],
            newest: vec!["u".into()],
        };
        let w = WeightsFile::zeros(layout);
        let gain = [vec![0.1], vec![0.0], vec![0.0]];
        assert_eq!(cancelled_thrust_gain(&w, &gain, &[], &[&[0.0][..]]), None);
        assert_eq!(cancelled_thrust_gain(&w, &gain, &[0], &[]), None);
        assert_eq!(cancelled_thrust_gain(&w, &gain, &[0], &[&[0.0][..]]), Some(0.0));
    }
}
