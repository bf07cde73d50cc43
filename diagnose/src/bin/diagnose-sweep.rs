//! `diagnose-sweep`: the concealed-data proof of `asv diagnose` over many seeds.
//!
//! ```text
//! cargo run --release -p diagnose --bin diagnose-sweep -- [--vessel paper|catamaran|x4] [--seeds N] [--first S] [--only NAME] [--threads T]
//! ```
//!
//! Runs every family in every form (truths drawn from the ranges of
//! [`diagnose::cases::draw`], fresh for each seed), the pairs of
//! [`diagnose::cases::PAIRS`], waves at Table I's full intensity, a clean
//! recording and the paper's case, each with seeds `S..S+N` (default 1..=5),
//! and prints one line per run and a Markdown table of the pass rate per
//! family and form. A run passes when the named set is the true one (no extra
//! findings), the named form is the true one, every parameter is within its
//! tolerance, and the held-out 5 s open-loop position error at least halves
//! (waves at full intensity: the one-step residual falls on every axis).
//! The table also counts the runs that pass with the open-loop criterion taken
//! over the noise floor ([`Outcome::passed_over_floor`]: the error the effects add
//! to the clean recording's at least halves), which matters on a hull whose
//! clean 5 s error is already most of the total (X4).
//! Each parameter is printed with the standard error the training recording
//! gives it when the truth's own families are fitted, started at the truth
//! ([`diagnose::cases::run_measuring`]; nothing is scored by it), and the
//! summary counts the truth parameters missed (fitted outside the tolerance,
//! or not found) and, of each, those whose tolerance is below that error:
//! misses a recording that cannot say them makes, rather than the diagnosis.
//! `--only` takes a case name (`thruster_deadzone/band`, `clean`, ...) or a
//! family id (all its forms), or several separated by commas.
//!
//! The `beyond/*` cases (issue 24) conceal a truth in a form no family has
//! ([`diagnose::cases::Beyond`]); a run passes when no family is named (only
//! the unexplained terms may be) and the mismatch is flagged. The summary
//! line counts the runs with no fake family, with the unexplained terms named,
//! and with the held-out 5 s open-loop error at least halved.
//!
//! `--vessel` runs the cases on another vessel (default `paper`): its spec as
//! the model, its truth scenario's hull and thrusters as the base truth, the
//! truths drawn from ranges scaled to it ([`diagnose::cases::draw_scaled`]) and
//! its own crew's campaign ([`diagnose::cases::Setup::crew`]). The paper's case
//! is replaced by the vessel's `truth` case ([`diagnose::cases::Case::truth`]);
//! cases that cannot run on the vessel are listed as skipped, with the reason.

use diagnose::cases::{run_measuring, Beyond, Case, Concealed, Outcome, Vessel, PAIRS};
use diagnose::family::Effect;

fn line(name: &str, seed: u64, o: &Outcome, ok: bool, ok_floor: bool) -> String {
    let params: Vec<String> = o
        .parameters
        .iter()
        .enumerate()
        .map(|(k, (_, p, truth, fit, within))| {
            let se =
                o.truth_se.get(k).filter(|s| s.0.is_finite()).map_or(String::new(), |s| format!(" (s.e. {:.4})", s.0));
            format!("{p} {fit:.4}/{truth:.4}{}{se}", if *within { "" } else { "!" })
        })
        .collect();
    let forms: Vec<String> = o.forms.iter().map(|(e, f)| format!("{e}/{f}")).collect();
    format!(
        "{}{} {name} seed {seed}: named [{}]{}{}{}{}; open loop 5 s {:.3} -> {:.3} m ({:.0} %; clean {:.3} m; conditioned {:.3} -> {:.3} m, floor {:.3} m, {:.0} of {} windows, {:.0} by the given model); one-step {:.4?} -> {:.4?}; {}; {:.1} s",
        if ok { "PASS" } else { "FAIL" },
        if ok == ok_floor { "" } else if ok_floor { " (passes over the floor)" } else { " (fails over the floor)" },
        o.named.join(", "),
        if forms.is_empty() { String::new() } else { format!(" forms [{}]", forms.join(", ")) },
        if o.set_correct && o.forms_correct { "" } else { " (wrong set or form)" },
        if o.extra_parameters.is_empty() {
            String::new()
        } else {
            format!(" (extra: {})", o.extra_parameters.join(", "))
        },
        if o.dropped.is_empty() { String::new() } else { format!(" (dropped as compensation: {})", o.dropped.join(", ")) },
        o.open_loop.0,
        o.open_loop.1,
        100.0 * (1.0 - o.open_loop.1 / o.open_loop.0),
        o.open_loop_floor,
        o.open_loop_conditioned.before,
        o.open_loop_conditioned.after,
        o.open_loop_conditioned.floor,
        o.open_loop_conditioned.effective_windows,
        o.open_loop_conditioned.windows,
        o.open_loop_conditioned.effective_windows_given,
        o.one_step.0,
        o.one_step.1,
        params.join(", "),
        o.seconds
    )
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    const USAGE: &str =
        "usage: diagnose-sweep [--vessel paper|catamaran|x4] [--seeds N] [--first S] [--only NAME[,NAME]] [--threads T]";
    if args.iter().any(|a| a == "--help" || a == "-h") {
        println!("{USAGE}");
        return;
    }
    // Every flag takes a value; anything else is refused before a sweep of minutes starts.
    for pair in args.chunks(2) {
        if !["--vessel", "--seeds", "--first", "--only", "--threads"].contains(&pair[0].as_str()) || pair.len() < 2 {
            eprintln!("diagnose-sweep: unexpected argument `{}`\n{USAGE}", pair.join(" "));
            std::process::exit(2);
        }
    }
    let value = |flag: &str| args.iter().position(|a| a == flag).and_then(|i| args.get(i + 1)).cloned();
    let number = |flag: &str, default: u64| match value(flag) {
        None => default,
        Some(v) => v.parse().unwrap_or_else(|_| {
            eprintln!("diagnose-sweep: {flag} {v}: expected a whole number");
            std::process::exit(2)
        }),
    };
    let seeds = number("--seeds", 5);
    let first = number("--first", 1);
    let threads = (number("--threads", 2) as usize).max(1);
    let only = value("--only");
    let vessel = match value("--vessel") {
        None => Vessel::Paper,
        Some(v) => match Vessel::from_id(&v) {
            Some(v) => v,
            None => {
                eprintln!("diagnose-sweep: --vessel {v}: expected paper, catamaran or x4");
                std::process::exit(2);
            }
        },
    };
    let mut cases: Vec<Case> = Concealed::all().into_iter().map(Case::concealed).collect();
    cases.push(Case::waves_full());
    // Truths in forms the library before issue 14 lacked, left out of it again.
    for (e, form) in Case::OUTSIDE {
        cases.push(Case::outside(Concealed::form(e, form)));
    }
    // Truths in forms no family has (issue 24): only the unexplained terms may be named.
    for b in Beyond::ALL {
        cases.push(Case::beyond(b));
    }
    for (a, b) in PAIRS {
        cases.push(Case::pair(Concealed::of(a), Concealed::of(b)));
    }
    // The whole environment at once (issue 24: waves were missed with wind and current).
    cases.push(Case::combined([Effect::Wind, Effect::Current, Effect::Waves].into_iter().map(Concealed::of).collect()));
    cases.push(Case::clean());
    cases.push(Case::paper());
    if vessel != Vessel::Paper {
        cases.push(Case::truth(vessel));
    }
    let cases: Vec<Case> = cases.into_iter().map(|c| c.on(vessel)).collect();
    let selected = |c: &Case| {
        only.as_deref().is_none_or(|list| {
            list.split(',').any(|o| {
                c.name == o || c.name.split('/').next() == Some(o) && !c.name.contains('+') && !c.name.contains(' ')
            })
        })
    };
    let (cases, skipped): (Vec<Case>, Vec<Case>) =
        cases.into_iter().filter(selected).partition(|c| c.skip_reason().is_none());
    let jobs: Vec<(usize, u64)> = (0..cases.len()).flat_map(|c| (first..first + seeds).map(move |s| (c, s))).collect();
    let next = std::sync::atomic::AtomicUsize::new(0);
    let results = std::sync::Mutex::new(Vec::new());
    std::thread::scope(|scope| {
        for _ in 0..threads {
            scope.spawn(|| loop {
                let j = next.fetch_add(1, std::sync::atomic::Ordering::SeqCst);
                let Some(&(c, seed)) = jobs.get(j) else { break };
                let o = run_measuring(&cases[c], seed, true);
                let ok = o.passed(&cases[c]);
                println!("{}", line(&cases[c].name, seed, &o, ok, o.passed_over_floor(&cases[c])));
                results.lock().expect("no thread panicked holding it").push((c, seed, o, ok));
            });
        }
    });
    let results = results.into_inner().expect("no thread panicked holding it");
    println!("\n| case | passed | named exactly | form named | parameters in tolerance | fit improves | no hull change | median 5 s open-loop change | passed, fit over the floor |");
    println!("|---|---|---|---|---|---|---|---|---|");
    let mut total = (0, 0, 0);
    let mut beyond = (0, 0, 0, 0);
    for (c, case) in cases.iter().enumerate() {
        let mine: Vec<&(usize, u64, Outcome, bool)> = results.iter().filter(|r| r.0 == c).collect();
        let n = mine.len();
        let count = |f: &dyn Fn(&Outcome) -> bool| mine.iter().filter(|r| f(&r.2)).count();
        let passed = mine.iter().filter(|r| r.3).count();
        let mut changes: Vec<f64> = mine.iter().map(|r| 100.0 * (r.2.open_loop.1 / r.2.open_loop.0 - 1.0)).collect();
        changes.sort_by(f64::total_cmp);
        let median = changes.get(n / 2).map_or("-".to_string(), |m| format!("{m:+.0} %"));
        let passed_floor = mine.iter().filter(|r| r.2.passed_over_floor(case)).count();
        println!(
            "| `{}` | **{passed}/{n}** | {}/{n} | {} | {}/{n} | {}/{n} | {}/{n} | {median} | {passed_floor}/{n} |",
            case.name,
            count(&|o| o.set_correct && o.extra_parameters.is_empty()),
            if case.forms().is_empty() { "-".to_string() } else { format!("{}/{n}", count(&|o| o.forms_correct)) },
            count(&|o| o.parameters.iter().all(|p| p.4)),
            count(&|o| o.improves(case)),
            count(&|o| !o.hull_extra(case)),
        );
        if case.beyond.is_some() {
            beyond.0 += mine.iter().filter(|r| !r.2.fake_family()).count();
            beyond.1 += n;
            beyond.2 += mine.iter().filter(|r| r.2.named.contains(&"unexplained_terms")).count();
            beyond.3 += mine
                .iter()
                .filter(|r| {
                    let c = &r.2.open_loop_conditioned;
                    c.after <= 0.5 * c.before && c.weights_hold()
                })
                .count();
        }
        total.0 += passed;
        total.1 += n;
        total.2 += passed_floor;
    }
    println!(
        "\ntotal: {}/{} runs passed; {}/{} with the fit criterion over the noise floor",
        total.0, total.1, total.2, total.1
    );
    // Truth parameters missed, fitted outside the tolerance or not found at
    // all, and how many of each the recording does not determine to that
    // tolerance (its standard error at the truth above it).
    let misses: Vec<(bool, bool)> = results
        .iter()
        .flat_map(|r| {
            let o = &r.2;
            (0..o.parameters.len())
                .filter(|&k| !o.parameters[k].4)
                .map(|k| (o.parameters[k].3.is_finite(), o.truth_se.get(k).is_some_and(|s| s.0 > s.1)))
        })
        .collect();
    let count =
        |fitted: bool, undetermined: bool| misses.iter().filter(|m| m.0 == fitted && (!undetermined || m.1)).count();
    println!(
        "truth parameters missed: {} fitted outside the tolerance ({} with the recording's standard error at the truth above it), {} not found ({} likewise)",
        count(true, false),
        count(true, true),
        count(false, false),
        count(false, true)
    );
    if beyond.1 > 0 {
        println!(
            "truths no family has: no fake family in {}/{} runs; unexplained terms named in {}/{}; held-out 5 s open-loop error at least halved in {}/{}",
            beyond.0, beyond.1, beyond.2, beyond.1, beyond.3, beyond.1
        );
    }
    for c in &skipped {
        println!("skipped `{}` on {}: {}", c.name, vessel.id(), c.skip_reason().unwrap_or_default());
    }
}
