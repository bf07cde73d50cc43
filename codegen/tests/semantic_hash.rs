//! The semantic spec hash: what the compiled-in solver dispatch keys on. Comments,
//! whitespace, key order, number spelling and documentation strings leave it
//! unchanged; any value the generated code computes with changes it.

use codegen::Spec;

fn hash(src: &str) -> u64 {
    Spec::parse(src, "asv.toml").unwrap_or_else(|e| panic!("{}", e.render())).semantic_hash
}

const ASV: &str = include_str!("../../asv.toml");
const COUPLED: &str = include_str!("../../specs/coupled.toml");

#[test]
fn comments_formatting_order_and_docs_do_not_change_it() {
    let base = hash(ASV);
    // Comments removed, blank lines and a trailing comment added.
    let uncommented: String = ASV
        .lines()
        .map(|l| match l.find('#') {
            Some(i) if !l[..i].contains('"') => l[..i].trim_end(),
            _ => l,
        })
        .collect::<Vec<_>>()
        .join("\n\n");
    assert_eq!(hash(&uncommented), base);
    assert_eq!(hash(&format!("# a note\n{ASV}\n# the end\n")), base);
    // Number spelling: 20.0 written as 20, 2e1 or 20.000.
    assert!(ASV.contains("state = [20.0, 20.0"));
    assert_eq!(hash(&ASV.replacen("state = [20.0, 20.0", "state = [20, 2e1", 1)), base);
    // The tables in another order: [cost] moved to the end.
    let start = ASV.find("\n[cost]").unwrap();
    let end = start + 1 + ASV[start + 1..].find("\n[").unwrap();
    let moved = format!("{}{}{}", &ASV[..start], &ASV[end..], &ASV[start..end]);
    assert_ne!(moved, ASV);
    assert_eq!(hash(&moved), base);
    // Expression spacing and parameter docs in the coupled spec.
    let c = hash(COUPLED);
    let doc = COUPLED.replacen("doc = \"Current speed\"", "doc = \"Speed of the current\"", 1);
    assert_ne!(doc, COUPLED);
    assert_eq!(hash(&doc), c);
}

#[test]
fn every_computed_value_changes_it() {
    let base = hash(ASV);
    let variants = [
        ASV.replacen("horizon = 40", "horizon = 39", 1),
        ASV.replacen("mass = [18.0, 36.0, 2.25]", "mass = [18.0, 36.0, 2.26]", 1),
        ASV.replacen("input = [1.0, 1.0, 1.0, 1.0]", "input = [1.0, 1.0, 1.0, 1.5]", 1),
        ASV.replacen("hidden = [64, 64]", "hidden = [64, 32]", 1),
        ASV.replacen("history = 2.2", "history = 2.0", 1),
        ASV.replacen("qp = \"active_set\"", "qp = \"clarabel\"", 1),
        ASV.replacen(
            "input = [1.0, 1.0, 1.0, 1.0]",
            "input = [1.0, 1.0, 1.0, 1.0]\ninput_rate = [0.0, 0.0, 0.0, 0.1]",
            1,
        ),
    ];
    for (i, v) in variants.iter().enumerate() {
        assert_ne!(v.as_str(), ASV, "variant {i} did not apply");
        assert_ne!(hash(v), base, "variant {i} kept the hash");
    }
    // And the specs of the three generated crates all differ.
    let nominal = hash(include_str!("../../specs/nominal.toml"));
    assert!(base != nominal && base != hash(COUPLED) && nominal != hash(COUPLED));
}

/// An all-zero `input_rate` is no rate cost: the solver and its hash are the
/// ones without the key.
#[test]
fn a_zero_input_rate_keeps_it() {
    let input = "input = [1.0, 1.0, 1.0, 1.0]";
    assert_eq!(hash(&ASV.replacen(input, &format!("{input}\ninput_rate = [0.0, 0.0, 0.0, 0.0]"), 1)), hash(ASV));
}

#[test]
fn residual_newest_changes_it_only_when_it_masks_something() {
    let newest = "newest = [\"f1\", \"f2\", \"f3\", \"f4\"]";
    assert!(ASV.contains(newest));
    let all = hash(&ASV.replacen(newest, "", 1));
    assert_eq!(hash(&ASV.replacen(newest, "newest = [\"u\", \"v\", \"r\", \"f1\", \"f2\", \"f3\", \"f4\"]", 1)), all);
    assert_ne!(hash(ASV), all);
    assert_ne!(hash(&ASV.replacen(newest, "newest = [\"f1\", \"f2\", \"f3\"]", 1)), hash(ASV));
}
