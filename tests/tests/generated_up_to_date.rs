//! The crates checked in under `generated/` are exactly what the generator
//! produces from their specs and the current templates, and generation is
//! deterministic. When this fails, regenerate: `cargo run -p codegen -- <spec>`.

use std::path::{Path, PathBuf};

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).parent().expect("tests/ sits in the workspace").to_path_buf()
}

/// Every spec with a checked-in crate, and that crate's folder.
const SPECS: &[(&str, &str)] = &[
    ("asv.toml", "generated/asv"),
    ("specs/nominal.toml", "generated/asv_nominal"),
    ("specs/coupled.toml", "generated/asv_coupled"),
    ("specs/input_rate.toml", "generated/asv_rate"),
];

#[test]
fn checked_in_crates_match_a_fresh_generation() {
    let mut stale = Vec::new();
    for (spec, dir) in SPECS {
        let (_, files) = codegen::generate_file(&root().join(spec)).unwrap_or_else(|e| panic!("{spec}: {e}"));
        let report = codegen::output::check(&root().join(dir), &files).unwrap();
        if !report.up_to_date() {
            stale.push(format!(
                "{dir} is stale (differs: {:?}, no longer generated: {:?}); run `cargo run -p codegen -- {spec}`",
                report.changed, report.stale
            ));
        }
    }
    assert!(stale.is_empty(), "{}", stale.join("\n"));
}

/// The C ABI crate beside the paper's model crate (`codegen asv.toml --c-api`).
#[test]
fn checked_in_c_api_crate_matches_a_fresh_generation() {
    let (spec, _) = codegen::generate_file(&root().join("asv.toml")).unwrap();
    let layout = codegen::emit::c_api::CApiLayout {
        package: "asv_capi".into(),
        model_path: "../asv".into(),
        model_package: None,
        runtime_path: "../../runtime".into(),
    };
    let files = codegen::emit::c_api::generate(&spec, &layout).unwrap();
    assert_eq!(files, codegen::emit::c_api::generate(&spec, &layout).unwrap(), "two generations differ");
    let report = codegen::output::check(&root().join("generated/asv_capi"), &files).unwrap();
    assert!(
        report.up_to_date(),
        "generated/asv_capi is stale (differs: {:?}, no longer generated: {:?}); run `cargo run -p codegen -- asv.toml --c-api`",
        report.changed,
        report.stale
    );
}

#[test]
fn generation_is_deterministic() {
    for (spec, _) in SPECS {
        let src = std::fs::read_to_string(root().join(spec)).unwrap();
        let (_, first) = codegen::generate(&src, spec).unwrap();
        let (_, second) = codegen::generate(&src, spec).unwrap();
        assert_eq!(first, second, "{spec}: two generations differ");
        // The directory the spec is read from does not leak into the output.
        let (_, elsewhere) = codegen::generate(&src, &format!("/some/other/place/{spec}")).unwrap();
        assert_eq!(first, elsewhere, "{spec}: output depends on the spec's path");
    }
}

/// The generated default crate's constants are the paper's (section IV-D, Table I).
#[test]
fn default_spec_carries_the_paper_controller() {
    assert_eq!((asv::NX, asv::NU, asv::N, asv::DT), (6, 4, 40, 0.1));
    assert_eq!(asv::MASS, [[18.0, 0.0, 0.0], [0.0, 36.0, 0.0], [0.0, 0.0, 2.25]]);
    assert_eq!(asv::DAMPING, [4.0, 5.33, 0.90]);
    assert_eq!(asv::WEIGHT_STATE, [20.0, 20.0, 5.0, 40.0, 40.0, 20.0]);
    assert_eq!(asv::WEIGHT_INPUT, [1.0; 4]);
    assert_eq!(asv::WEIGHT_TERMINAL, [100.0, 100.0, 25.0, 200.0, 200.0, 100.0]);
    assert_eq!((asv::INPUT_LOWER, asv::INPUT_UPPER), ([-6.0; 4], [6.0; 4]));
    assert_eq!(asv::THRUST_MATRIX, [[1.0, 1.0, 0.0, 0.0], [0.0, 0.0, 1.0, 1.0], [0.225, -0.225, 0.45, -0.45]]);
    // 2.2 s of history at 0.1 s: the newest sample plus the 22 before it, 7 features each.
    assert_eq!((asv::RESIDUAL_HISTORY, asv::RESIDUAL_FEATURES, asv::RESIDUAL_INPUTS), (22, 7, 161));
    assert_eq!(asv::RESIDUAL_HIDDEN, [64, 64]);
    assert_eq!(asv::RESIDUAL_OUTPUT_ROWS, [3, 4, 5]);
}

/// The expression graph, interpreted, agrees with the code generated from it;
/// both agree with the hand-written reference in `sensitivities.rs`.
#[test]
fn graph_interpreter_agrees_with_generated_code() {
    let src = std::fs::read_to_string(root().join("specs/coupled.toml")).unwrap();
    let spec = codegen::Spec::parse(&src, "coupled.toml").unwrap();
    let model = codegen::model::Model::build(&spec);
    let mut worst: f64 = 0.0;
    for i in 0..500 {
        let s = i as f64 / 500.0;
        let q = [s, 1.0 - s, 6.0 * s - 3.0, 1.2 * s - 0.6, 0.5 - s, 0.8 * s - 0.4];
        let f = [6.0 * s - 3.0, 2.0 - 4.0 * s, 5.0 * s * s - 2.0];
        let p = [0.4 * s, 3.0 * s, 5.0 - 2.0 * s, -1.0 + s];
        let interpreted = model.eval_qdot(&q, &f, &p);
        let mut generated = [0.0; 6];
        asv_coupled::model::nominal_dynamics(&q, &f, &p, &mut generated);
        for k in 0..6 {
            worst = worst.max((interpreted[k] - generated[k]).abs() / (1.0 + generated[k].abs()));
        }
    }
    assert!(worst < 1e-13, "interpreter and generated code differ by {worst:e}");
}
