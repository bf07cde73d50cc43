//! Does the step's speed depend on where the process's memory landed? Runs the
//! closed-loop RTI step in fresh processes (this binary re-executed, each with
//! its own address-space randomisation) and reports each start's tenth-percentile
//! step time and the spread. `cargo bench -p asv-tests --bench process_starts [-- STARTS [STEPS]]`.
//!
//! A child (`ASV_PROCESS_STARTS_CHILD=1`) prints one line per model: the name
//! and its tenth-percentile step time in microseconds.

mod common;

use common::{Loop, Nominal, Paper};
use runtime::{Model, QpBackend};
use std::process::Command;
use std::time::Instant;

const CHILD: &str = "ASV_PROCESS_STARTS_CHILD";

fn p10<M: Model>(residual: bool, steps: usize) -> f64 {
    let mut l = Loop::<M>::new(QpBackend::ActiveSet, residual);
    let mut t: Vec<f64> = (0..steps)
        .map(|_| {
            let start = Instant::now();
            l.step();
            start.elapsed().as_secs_f64() * 1e6
        })
        .collect();
    t.sort_by(f64::total_cmp);
    // The tenth percentile: a step preempted by another process (this machine is
    // shared) is slow for a reason that has nothing to do with the layout.
    t[t.len() / 10]
}

fn main() {
    // Cargo passes `--bench` to every bench target; numbers are ours.
    let numbers: Vec<usize> = std::env::args().skip(1).filter_map(|a| a.parse().ok()).collect();
    let starts = numbers.first().copied().unwrap_or(20);
    let steps = numbers.get(1).copied().unwrap_or(3000);
    if std::env::var_os(CHILD).is_some() {
        println!("nominal {:.3}", p10::<Nominal>(false, steps));
        println!("mlp {:.3}", p10::<Paper>(true, steps / 10));
        return;
    }
    let exe = std::env::current_exe().expect("own path");
    let mut runs: Vec<(f64, f64)> = Vec::new();
    for s in 0..starts {
        let out = Command::new(&exe).arg(steps.to_string()).env(CHILD, "1").output().expect("re-run itself");
        let text = String::from_utf8_lossy(&out.stdout);
        let value = |name: &str| -> f64 {
            text.lines()
                .find_map(|l| l.strip_prefix(name)?.trim().parse().ok())
                .unwrap_or_else(|| panic!("child {s} printed no {name} line: {text}"))
        };
        let (nominal, mlp) = (value("nominal "), value("mlp "));
        println!("start {:>2}: nominal {nominal:>8.2} us   mlp {mlp:>8.2} us", s + 1);
        runs.push((nominal, mlp));
    }
    for (name, pick) in [("nominal", 0usize), ("mlp", 1)] {
        let v: Vec<f64> = runs.iter().map(|r| if pick == 0 { r.0 } else { r.1 }).collect();
        let lo = v.iter().copied().fold(f64::INFINITY, f64::min);
        let hi = v.iter().copied().fold(0.0, f64::max);
        println!("{name}: {starts} starts, fastest p10 {lo:.2} us, slowest {hi:.2} us, slowest/fastest {:.3}", hi / lo);
    }
}
