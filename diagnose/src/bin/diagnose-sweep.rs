//! `diagnose-sweep`: the concealed-data proof of `asv diagnose` over many seeds.
//!
//! ```text
//! cargo run --release -p diagnose --bin diagnose-sweep -- [--seeds N] [--first S] [--only NAME]
//! ```
//!
//! Runs every single family, the pairs of [`diagnose::cases::PAIRS`], a clean
//! recording and the paper's case, each with seeds `S..S+N` (default 1..=5),
//! and prints one line per run and a pass count per case. A run passes when
//! the named set is the true one, every parameter is within its tolerance, and
//! the held-out 5 s open-loop position error at least halves.

use diagnose::cases::{run, Case, PAIRS};
use diagnose::family::Effect;
use sim::scenario::Scenario;

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let value = |flag: &str| args.iter().position(|a| a == flag).and_then(|i| args.get(i + 1)).cloned();
    let seeds: u64 = value("--seeds").and_then(|v| v.parse().ok()).unwrap_or(5);
    let first: u64 = value("--first").and_then(|v| v.parse().ok()).unwrap_or(1);
    let only = value("--only");
    let mut cases: Vec<(String, Case, Vec<fn(&mut Scenario)>)> = Vec::new();
    for e in Effect::ALL {
        cases.push((e.id().to_string(), Case::single(e), Vec::new()));
    }
    for (a, b) in PAIRS {
        let (case, sa, sb) = Case::pair(a, b);
        cases.push((format!("{}+{}", a.id(), b.id()), case, vec![sa, sb]));
    }
    cases.push(("clean".into(), Case::clean(), Vec::new()));
    cases.push(("paper".into(), Case::paper(), Vec::new()));
    let mut total = (0, 0);
    let mut summary = Vec::new();
    for (name, case, extra) in &cases {
        if only.as_deref().is_some_and(|o| o != name) {
            continue;
        }
        let mut passed = 0;
        for seed in first..first + seeds {
            let o = run(case, extra, seed);
            let ok = o.passed(case);
            passed += ok as usize;
            let params: Vec<String> = o
                .parameters
                .iter()
                .map(|(_, p, truth, fit, within)| format!("{p} {fit:.4}/{truth}{}", if *within { "" } else { "!" }))
                .collect();
            println!(
                "{} {name} seed {seed}: named [{}]{}{}; open loop 5 s {:.3} -> {:.3} m ({:.0} %); {}; {:.1} s",
                if ok { "PASS" } else { "FAIL" },
                o.named.join(", "),
                if o.set_correct { "" } else { " (wrong set)" },
                if o.extra_parameters.is_empty() {
                    String::new()
                } else {
                    format!(" (extra: {})", o.extra_parameters.join(", "))
                },
                o.open_loop.0,
                o.open_loop.1,
                100.0 * (1.0 - o.open_loop.1 / o.open_loop.0),
                params.join(", "),
                o.seconds
            );
        }
        total.0 += passed;
        total.1 += seeds as usize;
        summary.push(format!("{name}: {passed}/{seeds}"));
    }
    println!("\n{}", summary.join("\n"));
    println!("total: {}/{} runs passed", total.0, total.1);
}
