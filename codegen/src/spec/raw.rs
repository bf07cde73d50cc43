//! `asv.toml` as written: serde structs that mirror the file one to one.
//!
//! Every value the validator may complain about is wrapped in [`Spanned`] so
//! the complaint can point at it. Unknown keys are rejected here
//! (`deny_unknown_fields`); the loader turns serde's message into one with the
//! closest valid key.

use indexmap::IndexMap;
use serde::Deserialize;
use toml::Spanned;

pub type Num = Spanned<f64>;
pub type Vector = Spanned<Vec<Num>>;
pub type Matrix = Spanned<Vec<Vector>>;

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawSpec {
    pub solver: Spanned<RawSolver>,
    pub vehicle: Spanned<RawVehicle>,
    pub cost: Spanned<RawCost>,
    pub bounds: Spanned<RawBounds>,
    pub residual: Option<Spanned<RawResidual>>,
    #[serde(default)]
    pub parameters: IndexMap<Spanned<String>, Spanned<RawParameter>>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawSolver {
    pub name: Spanned<String>,
    pub horizon: Spanned<i64>,
    pub dt: Num,
    pub integrator: Option<Spanned<String>>,
    pub substeps: Option<Spanned<i64>>,
    pub qp: Option<Spanned<String>>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawVehicle {
    pub mass: Option<Vector>,
    pub mass_matrix: Option<Matrix>,
    pub damping: Vector,
    pub damping_quadratic: Option<Vector>,
    pub thrusters: Spanned<RawThrusters>,
    #[serde(default)]
    pub force: Vec<Spanned<RawForce>>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawThrusters {
    pub a: Option<Num>,
    pub b: Option<Num>,
    pub matrix: Option<Matrix>,
    pub layout: Option<Spanned<Vec<Spanned<RawPlacement>>>>,
}

/// One thruster of `[vehicle.thrusters] layout`.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawPlacement {
    pub x: Num,
    pub y: Num,
    pub angle_deg: Num,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawForce {
    pub axis: Spanned<String>,
    pub expr: Spanned<String>,
    pub label: Option<String>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawCost {
    pub state: Vector,
    pub input: Option<Vector>,
    pub input_rate: Option<Vector>,
    pub terminal: Vector,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawBounds {
    pub input: Spanned<RawBox>,
    pub state: Option<Spanned<RawStateBox>>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawBox {
    pub lower: Vector,
    pub upper: Vector,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawStateBox {
    pub lower: Vector,
    pub upper: Vector,
    pub penalty: Option<Num>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawResidual {
    pub history: Num,
    pub hidden: Spanned<Vec<Spanned<i64>>>,
    pub activation: Option<Spanned<String>>,
    pub features: Option<Spanned<Vec<Spanned<String>>>>,
    pub newest: Option<Spanned<Vec<Spanned<String>>>>,
    pub outputs: Option<Spanned<Vec<Spanned<String>>>>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawParameter {
    pub default: Option<Num>,
    pub doc: Option<String>,
    pub unit: Option<String>,
}
