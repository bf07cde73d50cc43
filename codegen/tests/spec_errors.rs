//! Every class of bad input gets an error that names the file, the line and
//! column of the offending text, and what was expected.

use codegen::Spec;

const BASE: &str = include_str!("../../asv.toml");

/// Replaces `from` (which must occur once) in the default spec and returns the
/// new text and the 1-based line and column of `marker` in it.
fn edit(from: &str, to: &str, marker: &str) -> (String, usize, usize) {
    assert_eq!(BASE.matches(from).count(), 1, "`{from}` must occur once in asv.toml");
    let src = BASE.replacen(from, to, 1);
    // The marker is looked for from where the edit starts.
    let start = BASE.find(from).unwrap();
    let at = start + src[start..].find(marker).unwrap_or_else(|| panic!("marker `{marker}` not in edited spec"));
    let line = src[..at].matches('\n').count() + 1;
    let col = at - src[..at].rfind('\n').map_or(0, |i| i + 1) + 1;
    (src, line, col)
}

/// Parses `src`, expecting failure; returns the rendered errors.
fn errors(src: &str) -> String {
    match Spec::parse(src, "asv.toml") {
        Ok(_) => panic!("spec was accepted:\n{src}"),
        Err(e) => e.render(),
    }
}

fn assert_error(from: &str, to: &str, marker: &str, expect: &[&str]) {
    let (src, line, col) = edit(from, to, marker);
    let out = errors(&src);
    let at = format!("asv.toml:{line}:{col}");
    assert!(out.contains(&at), "expected location {at} in:\n{out}");
    for e in expect {
        assert!(out.contains(e), "expected `{e}` in:\n{out}");
    }
}

#[test]
fn the_default_spec_is_valid() {
    let spec = Spec::parse(BASE, "asv.toml").unwrap();
    assert_eq!(spec.horizon, 40);
    assert_eq!(spec.residual.as_ref().unwrap().history_samples, 22);
}

#[test]
fn unknown_key_suggests_the_closest_name() {
    assert_error("damping = [4.0", "dampng = [4.0", "dampng", &["unknown key `dampng`", "did you mean `damping`?"]);
    assert_error(
        "[residual]\n",
        "[residual]\nhiden = [3]\n",
        "hiden",
        &["unknown key `hiden`", "did you mean `hidden`?"],
    );
    assert_error("[solver]\n", "[solver]\nintegratr = \"rk4\"\n", "integratr", &["did you mean `integrator`?"]);
}

#[test]
fn unknown_table_is_reported() {
    assert_error("[cost]\n", "[costs]\nx = 1\n[cost]\n", "costs", &["unknown key `costs`", "did you mean `cost`?"]);
}

#[test]
fn missing_key_is_named() {
    let (src, _, _) = edit("dt = 0.1 ", "", "#");
    let out = errors(&src);
    assert!(out.contains("missing key `dt`"), "{out}");
    assert!(out.contains("asv.toml:"), "{out}");
}

#[test]
fn wrong_vector_length() {
    assert_error(
        "mass = [18.0, 36.0, 2.25]",
        "mass = [18.0, 36.0]",
        "[18.0, 36.0]",
        &["mass needs 3 numbers, found 2"],
    );
    assert_error(
        "state = [20.0, 20.0, 5.0, 40.0, 40.0, 20.0]",
        "state = [20.0, 20.0, 5.0, 40.0, 40.0]",
        "[20.0, 20.0, 5.0, 40.0, 40.0]",
        &["cost.state needs 6 numbers, found 5"],
    );
    assert_error(
        "input = [1.0, 1.0, 1.0, 1.0]",
        "input = [1.0, 1.0, 1.0]",
        "[1.0, 1.0, 1.0]",
        &["cost.input needs 4 numbers, found 3"],
    );
}

#[test]
fn non_positive_and_non_finite_masses() {
    assert_error("mass = [18.0, 36.0, 2.25]", "mass = [18.0, -36.0, 2.25]", "-36.0", &["mass[1] must be positive"]);
    assert_error("mass = [18.0, 36.0, 2.25]", "mass = [18.0, 36.0, nan]", "nan", &["mass[2] must be a finite number"]);
    assert_error("mass = [18.0, 36.0, 2.25]", "mass = [0.0, 36.0, 2.25]", "0.0, 36.0", &["mass[0] must be positive"]);
}

#[test]
fn mass_matrix_must_be_symmetric_positive_definite() {
    assert_error(
        "mass = [18.0, 36.0, 2.25]",
        "mass_matrix = [[18.0, 0.0, 0.0], [0.0, 36.0, 40.0], [0.0, 40.0, 2.25]]",
        "[[18.0",
        &["mass_matrix is not positive definite"],
    );
    assert_error(
        "mass = [18.0, 36.0, 2.25]",
        "mass_matrix = [[18.0, 0.0, 0.0], [0.0, 36.0, 1.0], [0.0, 2.0, 2.25]]",
        "[[18.0",
        &["mass_matrix must be symmetric"],
    );
    assert_error(
        "mass = [18.0, 36.0, 2.25]",
        "mass_matrix = [[18.0, 0.0, 0.0], [0.0, 36.0, 1.0]]",
        "[[18.0",
        &["mass_matrix needs 3 rows, found 2"],
    );
}

#[test]
fn negative_weights() {
    assert_error(
        "terminal = [100.0, 100.0, 25.0, 200.0, 200.0, 100.0]",
        "terminal = [100.0, 100.0, -25.0, 200.0, 200.0, 100.0]",
        "-25.0",
        &["cost.terminal[2] = -25 is negative"],
    );
    let input = "input = [1.0, 1.0, 1.0, 1.0]";
    assert_error(
        input,
        &format!("{input}\ninput_rate = [1.0, -2.0, 1.0, 1.0]"),
        "-2.0",
        &["cost.input_rate[1] = -2 is negative"],
    );
    assert_error(
        input,
        &format!("{input}\ninput_rate = [1.0, 2.0]"),
        "[1.0, 2.0]",
        &["cost.input_rate needs 4 numbers, found 2"],
    );
}

#[test]
fn zero_horizon() {
    assert_error("horizon = 40", "horizon = 0", "0 ", &["horizon must be at least 1, found 0", "N = 40"]);
}

#[test]
fn wrong_types_are_reported_where_they_are() {
    assert_error("horizon = 40", "horizon = \"forty\"", "\"forty\"", &["integer"]);
}

#[test]
fn toml_syntax_errors_have_a_position() {
    assert_error("dt = 0.1 ", "dt = = 0.1 ", "= 0.1 ", &["error:"]);
}

#[test]
fn unparseable_expression_points_into_the_expression() {
    let force = "[[vehicle.force]]\naxis = \"surge\"\nexpr = \"-7.5*abs(u)*u + (v\"\n\n[cost]";
    assert_error("[cost]", force, "\"\n\n[cost]", &["in force expression: expected `)` to close the parenthesis"]);
    let force = "[[vehicle.force]]\naxis = \"surge\"\nexpr = \"-7.5*abs(u)*u $ 2\"\n\n[cost]";
    assert_error("[cost]", force, "$", &["unexpected character `$`"]);
}

/// Nesting past `codegen::expr::MAX_DEPTH` is a located error, not a stack overflow.
#[test]
fn deeply_nested_expression_is_an_error() {
    let deep = format!("{}u{}", "(".repeat(10_000), ")".repeat(10_000));
    let force = format!("[[vehicle.force]]\naxis = \"surge\"\nexpr = \"{deep}\"\n\n[cost]");
    let (src, line, _) = edit("[cost]", &force, "(");
    let out = errors(&src);
    assert!(out.contains(&format!("asv.toml:{line}:")), "{out}");
    assert!(out.contains("nests more than 200 levels deep"), "{out}");
    let chain = vec!["u"; 10_000].join("+");
    let force = format!("[[vehicle.force]]\naxis = \"surge\"\nexpr = \"{chain}\"\n\n[cost]");
    assert!(errors(&BASE.replacen("[cost]", &force, 1)).contains("nests more than 200 levels deep"));
    // 200 levels are fine.
    let ok = format!("{}u{}", "(".repeat(199), ")".repeat(199));
    let force = format!("[[vehicle.force]]\naxis = \"surge\"\nexpr = \"{ok}\"\n\n[cost]");
    Spec::parse(&BASE.replacen("[cost]", &force, 1), "asv.toml").unwrap();
}

#[test]
fn unknown_variable_in_expression() {
    let force = "[[vehicle.force]]\naxis = \"surge\"\nexpr = \"-7.5*abs(uu)*u\"\n\n[cost]";
    assert_error("[cost]", force, "uu", &["unknown variable `uu`", "did you mean `u`?"]);
    let force = "[[vehicle.force]]\naxis = \"surge\"\nexpr = \"2*sinh(psi)\"\n\n[cost]";
    assert_error("[cost]", force, "sinh", &["unknown function `sinh`", "did you mean `sin`?"]);
    let force = "[[vehicle.force]]\naxis = \"heave\"\nexpr = \"u\"\n\n[cost]";
    assert_error("[cost]", force, "\"heave\"", &["unknown axis `heave`"]);
}

#[test]
fn parameters_are_usable_in_expressions_and_checked() {
    let src = BASE.replacen(
        "[cost]",
        "[[vehicle.force]]\naxis = \"surge\"\nexpr = \"-2*(u - current)\"\n\n[parameters]\ncurrent = { default = 0.1 }\n\n[cost]",
        1,
    );
    let spec = Spec::parse(&src, "asv.toml").unwrap();
    assert_eq!(spec.parameters[0].name, "current");
    assert_error(
        "[cost]",
        "[parameters]\nu = { default = 0.0 }\n\n[cost]",
        "u = {",
        &["parameter name `u` is already"],
    );
}

#[test]
fn residual_history_must_be_whole_periods() {
    assert_error(
        "history = 2.2",
        "history = 2.25",
        "2.25",
        &["not a whole number of control periods", "use 2.2 s or 2.3 s"],
    );
    assert_error("[\"u\", \"v\", \"r\", \"f1\"", "[\"u\", \"w\", \"r\", \"f1\"", "\"w\"", &["unknown feature `w`"]);
}

#[test]
fn several_errors_are_reported_together() {
    let src = BASE.replacen("horizon = 40", "horizon = 0", 1).replacen("dt = 0.1", "dt = -0.1", 1);
    let out = errors(&src);
    assert!(out.contains("horizon must be at least 1") && out.contains("dt must be a positive"), "{out}");
    assert!(out.contains("has 2 errors"), "{out}");
}

#[test]
fn parameter_names_the_generated_code_uses_are_refused() {
    for (name, expect) in [
        ("t0", "is reserved"),
        ("qdot", "is reserved"),
        ("type", "is reserved"),
        ("pow", "is reserved"),
        ("psi", "is already a state"),
        ("sin", "is already a state, input, function"),
    ] {
        let table = format!("[parameters]\n{name} = {{ default = 0.0 }}\n\n[cost]");
        assert_error("[cost]", &table, &format!("{name} = {{"), &[expect]);
    }
    let table = "[parameters]\nk = { default = 0.0 }\nK = { default = 1.0 }\n\n[cost]";
    assert_error("[cost]", table, "K = {", &["differ only in case"]);
}

#[test]
fn near_singular_mass_matrix_is_refused() {
    assert_error(
        "mass = [18.0, 36.0, 2.25]",
        "mass_matrix = [[1e-110, 1e-112, 0.0], [1e-112, 1e-110, 0.0], [0.0, 0.0, 1e-110]]",
        "[[1e-110",
        &["too close to singular"],
    );
}

#[test]
fn oversized_residual_is_refused() {
    assert_error("hidden = [64, 64]", "hidden = [4096, 4096]", "[4096, 4096]", &["more than the supported"]);
}

#[test]
fn windows_line_endings_render_without_panicking() {
    let src = BASE.replace('\n', "\r\n").replacen("name = \"asv\"", "name = \"asv", 1);
    let out = errors(&src);
    assert!(out.contains("asv.toml:"), "{out}");
}

#[test]
fn parameter_docs_with_control_characters_generate_valid_code() {
    let src = BASE.replacen(
        "[cost]",
        "[parameters]\nc = { default = 0.5, doc = \"tab\\there \\u0001 \\\"quoted\\\"\" }\n\n[cost]",
        1,
    );
    let (_, files) = codegen::generate(&src, "asv.toml").expect("generates");
    let consts = files.iter().find(|f| f.path.ends_with("consts.rs")).unwrap();
    assert!(consts.contents.contains("pub const C: usize = 0;"));
}

#[test]
fn qp_solver_choice_is_checked() {
    assert_error("qp = \"active_set\"", "qp = \"osqp\"", "\"osqp\"", &["unknown QP solver `osqp`"]);
    let bounds = "[bounds.state]\nlower = [-inf, -inf, -inf, -1.0, -1.0, -1.0]\nupper = [inf, inf, inf, 1.0, 1.0, 1.0]\n\n[residual]";
    let out = errors(&BASE.replacen("[residual]", bounds, 1));
    let line = BASE.lines().position(|l| l.starts_with("qp = ")).unwrap() + 1;
    assert!(out.contains(&format!("asv.toml:{line}:6")) && out.contains("handles input bounds only"), "{out}");
    // Without an explicit choice, soft state bounds select Clarabel.
    let src = BASE.replacen("qp = \"active_set\"", "", 1).replacen("[residual]", bounds, 1);
    assert_eq!(Spec::parse(&src, "asv.toml").unwrap().qp, codegen::spec::QpSolver::Clarabel);
}

/// Zero input weights on thrusters whose columns of the thrust matrix are
/// dependent make the QP's Hessian singular: rejected at generation. The same
/// zeros on inputs that each move the vessel their own way are fine.
#[test]
fn input_weights_that_make_the_qp_singular_are_rejected() {
    assert_error(
        "input = [1.0, 1.0, 1.0, 1.0]",
        "input = [0.0, 0.0, 0.0, 0.0]",
        "[0.0",
        &["f1, f2, f3, f4 have no weight", "QP's Hessian is singular", "positive weight"],
    );
    // Three of the paper's four thrusters are independent (surge pair and one sway).
    for ok in ["[0.0, 0.0, 0.0, 1.0]", "[0.0, 0.0, 1.0, 1.0]", "[0.0, 1.0, 1.0, 1.0]"] {
        let src = BASE.replacen("input = [1.0, 1.0, 1.0, 1.0]", &format!("input = {ok}"), 1);
        Spec::parse(&src, "asv.toml").unwrap_or_else(|e| panic!("{ok}: {}", e.render()));
    }
}

#[test]
fn residual_newest_names_some_of_the_features() {
    let newest = "newest = [\"f1\", \"f2\", \"f3\", \"f4\"]";
    assert_error(
        newest,
        "newest = [\"f1\", \"f5\"]",
        "\"f5\"",
        &["`f5` is not one of residual.features", "did you mean `f1`?", "`u`, `v`, `r`, `f1`, `f2`, `f3`, `f4`"],
    );
    assert_error(newest, "newest = [\"f1\", \"psi\"]", "\"psi\"", &["`psi` is not one of residual.features"]);
    assert_error(newest, "newest = [\"f2\", \"f2\"]", "\"f2\"]", &["newest feature `f2` is listed twice"]);
}

#[test]
fn residual_newest_sets_the_structure() {
    let parse = |newest: &str| {
        let src = BASE.replacen("newest = [\"f1\", \"f2\", \"f3\", \"f4\"]", newest, 1);
        Spec::parse(&src, "asv.toml").unwrap_or_else(|e| panic!("{}", e.render())).residual.unwrap()
    };
    // The shipped spec: the thrusts only, so the residual is held over the RK4 stages.
    let r = parse("newest = [\"f1\", \"f2\", \"f3\", \"f4\"]");
    assert_eq!((r.newest.clone(), r.masked_newest()), (vec![3, 4, 5, 6], vec![0, 1, 2]));
    assert!(!r.sees_all_newest() && r.held_over_stages());
    // Written in any order, kept in the features' order.
    assert_eq!(parse("newest = [\"f4\", \"f1\"]").newest, vec![3, 6]);
    // A state among them: masked columns, but no hold over the stages.
    let r = parse("newest = [\"u\", \"f1\"]");
    assert!(!r.sees_all_newest() && !r.held_over_stages());
    // Nothing of the newest sample: held, the history alone.
    let r = parse("newest = []");
    assert!(r.newest.is_empty() && r.held_over_stages());
    // Without the key, or listing every feature: the general residual.
    for r in [parse(""), parse("newest = [\"u\", \"v\", \"r\", \"f1\", \"f2\", \"f3\", \"f4\"]")] {
        assert!(r.sees_all_newest() && !r.held_over_stages() && r.masked_newest().is_empty());
    }
}
