//! `lwrd paper`: the paper's simulations and experiments, reproduced in simulation
//! ([`crate::paper`]): CSV time series, a JSON summary and PNG plots per scenario.

use super::Result;
use std::path::PathBuf;

/// `lwrd paper`'s arguments.
#[derive(Debug, clap::Args)]
// The doc comments are clap's help texts: units in brackets, not links.
#[allow(rustdoc::broken_intra_doc_links)]
pub struct PaperArgs {
    /// Which one.
    #[arg(value_enum)]
    pub scenario: Scenario,
    /// Output folder (default out/paper/SCENARIO).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Simulated time per run [s] (default: the scenario's, 10 s; 12 s and 13 s for the
    /// LWR experiments; 6 s per Monte Carlo draw).
    #[arg(long)]
    pub duration: Option<f64>,
    /// Monte Carlo draws, 1..=100000 (default 2000; 200 for `robustness`).
    #[arg(long)]
    pub draws: Option<usize>,
    /// `robustness`, `montecarlo`: run only shard I of N (`--shard 3/8`): the cases (draws)
    /// whose number is I − 1 modulo N; `lwrd paper merge` joins the shards' folders.
    #[arg(long, value_name = "I/N")]
    pub shard: Option<crate::paper::robustness::Shard>,
    /// `merge`: the shards' output folders.
    #[arg(value_name = "SHARD_DIR")]
    pub shards: Vec<PathBuf>,
    /// Monte Carlo seed (the same seed gives the same draws).
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// LWR experiments: the controller uses the ISIR parameter set, the plant the Gaz set.
    #[arg(long)]
    pub mismatch: bool,
    /// LWR experiments: on the flexible robot (elastic joints behind the KRC's torque loop,
    /// as the simulated KRC) instead of the rigid one.
    #[arg(long)]
    pub flexible: bool,
    /// `lwr-exp2`: experiment #1's motion runs at this fraction of its speed, 0..=1, while
    /// the disturbances act (0 holds the start pose; default 0.5: the paper moved slowly).
    #[arg(long)]
    pub speed: Option<f64>,
    /// Plant RK4 sub-steps per control period.
    #[arg(long, default_value_t = 1)]
    pub substeps: usize,
    /// The folder with the model and hierarchy files.
    #[arg(long, default_value = "config")]
    pub config_dir: PathBuf,
}

/// The paper's scenarios.
#[derive(Debug, Clone, Copy, PartialEq, clap::ValueEnum)]
pub enum Scenario {
    /// Simulation #1: convergence from initial errors while tracking (Fig. 10).
    Sim1,
    /// Simulation #2: tracking with model errors and unmodelled friction (Figs. 11, 12).
    Sim2,
    /// Simulation #3: physical interaction while tracking (Figs. 14-16).
    Sim3,
    /// 2000 random model errors (Fig. 13), on every core.
    Montecarlo,
    /// Experiment #1 on the LWR: tracking, with and without the γ terms (Figs. 18, 19).
    LwrExp1,
    /// Experiment #2 on the LWR: disturbances while moving slowly (Fig. 20).
    LwrExp2,
    /// Experiment #1 on the flexible LWR as its parameters vary, one at a time and in a
    /// Monte Carlo (`--shard I/N` for a part of it).
    Robustness,
    /// Joins the folders of a study's shards, robustness or Monte Carlo (`lwrd paper merge
    /// --out DIR SHARD_DIR...`), into its summary and plots.
    Merge,
}

fn print_summaries<'a>(runs: impl IntoIterator<Item = &'a crate::paper::RunSummary>) {
    for run in runs {
        println!("{}", run.label);
        println!("  {:<22} {:>12} {:>12} {:>12}", "level", "max error", "mean error", "peak V [J]");
        for l in &run.levels {
            println!(
                "  {:<22} {:>9.3e} {:<2} {:>9.3e} {:<2} {:>12.3e}",
                l.name, l.max_error, l.unit, l.mean_error, l.unit, l.peak_energy
            );
        }
        println!("  max |τ| {:.1}", run.max_torque);
    }
}

fn print_window_peaks(windows: &[crate::paper::WindowPeaks]) {
    for w in windows {
        println!(
            "peak V [J] while the disturbance of {:.1}-{:.1} s acts, per level",
            w.start, w.end
        );
        for (label, peaks) in &w.peak_energy {
            let peaks: Vec<String> = peaks.iter().map(|p| format!("{p:>10.3e}")).collect();
            println!("  {label:<22} {}", peaks.join(" "));
        }
    }
}

/// The shards given to `lwrd paper merge`: every folder of one kind of study.
enum Shards {
    Robustness(Vec<crate::paper::robustness::Study>),
    MonteCarlo(Vec<crate::paper::MonteCarloDraws>),
}

/// Reads the shards' folders: each holds `rows.json` (a robustness shard) or `draws.json`
/// (a Monte Carlo shard), all of the same kind.
fn read_shards(dirs: &[PathBuf]) -> Result<Shards> {
    use crate::paper;
    let robustness = |d: &PathBuf| d.join("rows.json").exists();
    if let Some(d) = dirs.iter().find(|d| !robustness(d) && !d.join(paper::DRAWS_FILE).exists()) {
        return Err(format!(
            "{} holds neither rows.json (a robustness shard) nor {} (a Monte Carlo shard)",
            d.display(),
            paper::DRAWS_FILE
        )
        .into());
    }
    match (dirs.iter().find(|d| robustness(d)), dirs.iter().find(|d| !robustness(d))) {
        (Some(r), Some(m)) => Err(format!(
            "shards of different kinds of study: {} holds a robustness study's rows.json, {} a \
             Monte Carlo's {}",
            r.display(),
            m.display(),
            paper::DRAWS_FILE
        )
        .into()),
        (Some(_), None) => Ok(Shards::Robustness(
            dirs.iter().map(|d| paper::read_study(d)).collect::<std::result::Result<_, _>>()?,
        )),
        _ => Ok(Shards::MonteCarlo(
            dirs.iter().map(|d| paper::read_draws(d)).collect::<std::result::Result<_, _>>()?,
        )),
    }
}

/// Writes a robustness study (or shard) and prints its summary.
fn report_robustness(study: &crate::paper::robustness::Study, dir: &std::path::Path) -> Result<()> {
    match crate::paper::write_robustness(study, dir)? {
        Some(summary) => print_robustness(&summary),
        None => println!(
            "shard: {} of {} cases; join the shards with `lwrd paper merge`",
            study.rows.len(),
            study.cases
        ),
    }
    Ok(())
}

/// Writes a Monte Carlo study (or shard) and prints its aggregates.
fn report_montecarlo(study: &crate::paper::MonteCarloDraws, dir: &std::path::Path) -> Result<()> {
    match crate::paper::write_montecarlo(study, dir)? {
        Some(report) => {
            for c in &report.controllers {
                println!("{}", c.label);
                for (i, name) in c.levels.iter().enumerate() {
                    println!(
                        "  {:<22} average {:>9.3e}  mean max {:>9.3e}  max {:>9.3e}",
                        name, c.average_error[i], c.mean_max_error[i], c.max_error[i]
                    );
                }
            }
        }
        None => println!(
            "shard: {} of {} draws; join the shards with `lwrd paper merge`",
            study.draws.len(),
            study.plan.draws
        ),
    }
    Ok(())
}

fn print_robustness(summary: &crate::paper::robustness::Summary) {
    let fmt = |v: Option<f64>| v.map_or("—".to_owned(), |v| format!("{v}"));
    println!("one factor at a time (experiment #1, Table III, the flexible LWR):");
    for f in &summary.factors {
        println!(
            "  {}  (unstable below: {}, above: {}; loses track below: {}, above: {})",
            f.name,
            fmt(f.breaks_below),
            fmt(f.breaks_above),
            fmt(f.loses_track_below),
            fmt(f.loses_track_above)
        );
        for r in &f.rows {
            let errors: Vec<String> = r.max_error.iter().map(|e| format!("{e:9.3e}")).collect();
            println!(
                "    {:>10}  {:<8} errors {}  check margin {:>8}  flexible {:>8}{}",
                fmt(r.value),
                match (r.stable, r.tracks) {
                    (true, true) => "tracks",
                    (true, false) => "degraded",
                    _ => "UNSTABLE",
                },
                errors.join(" "),
                r.check_margin.map_or("singular".to_owned(), |m| format!("{m:.3}")),
                r.flexible_margin.map_or("none".to_owned(), |m| format!("{m:.3}")),
                r.failure.as_ref().map_or(String::new(), |f| format!("  ({f})"))
            );
        }
    }
    let m = &summary.montecarlo;
    println!("Monte Carlo: {} of {} draws stable, {} tracking", m.stable, m.draws, m.tracking);
    for (p, s, n) in &m.by_period {
        println!("  period {p} ms: {s} of {n} stable");
    }
    for (d, s, n) in &m.by_delay {
        println!("  {d} cycle(s) of extra delay: {s} of {n} stable");
    }
    println!(
        "  stable draws: median max error per level {:.3e} {:.3e} {:.3e}, largest {:.3e} {:.3e} {:.3e}",
        m.median_error[0],
        m.median_error[1],
        m.median_error[2],
        m.max_error[0],
        m.max_error[1],
        m.max_error[2]
    );
    println!(
        "the sampled-data check said stable where the flexible simulation failed in {} case(s){}",
        summary.disagreements.len(),
        if summary.disagreements.is_empty() {
            String::new()
        } else {
            format!(": {:?}", summary.disagreements)
        }
    );
    println!(
        "the flexible check (springs and torque loop, linearised at rest) said stable where \
         the flexible simulation failed in {} case(s){}",
        summary.flexible_disagreements.len(),
        if summary.flexible_disagreements.is_empty() {
            String::new()
        } else {
            format!(": {:?}", summary.flexible_disagreements)
        }
    );
}

/// `lwrd paper`: runs the scenario of `args`, writes its files and prints its summary.
///
/// # Errors
/// A set-up that does not load, a bad `--duration`, a run or a file that fails.
pub fn paper(args: PaperArgs) -> Result<()> {
    let PaperArgs {
        scenario,
        out,
        duration,
        draws,
        shard,
        shards,
        seed,
        mismatch,
        flexible,
        speed,
        substeps,
        config_dir,
    } = args;
    use crate::paper;
    let mut setup = paper::Setup::new(&config_dir)?;
    setup.substeps = substeps;
    setup.flexible = flexible;
    if flexible && !matches!(scenario, Scenario::LwrExp1 | Scenario::LwrExp2) {
        return Err("--flexible is for lwr-exp1 and lwr-exp2".into());
    }
    let merged = if scenario == Scenario::Merge {
        if shards.is_empty() {
            return Err("lwrd paper merge needs the shards' folders".into());
        }
        Some(read_shards(&shards)?)
    } else {
        None
    };
    let name = match &merged {
        Some(Shards::Robustness(_)) => "robustness".to_owned(),
        Some(Shards::MonteCarlo(_)) => "montecarlo".to_owned(),
        None => format!("{scenario:?}").to_lowercase().replace("lwrexp", "lwr-exp"),
    };
    let dir = out.unwrap_or_else(|| PathBuf::from("out/paper").join(&name));
    if let Some(d) = duration.filter(|d| !(d.is_finite() && *d > 0.0)) {
        return Err(format!("--duration must be a positive number of seconds, got {d}").into());
    }
    if let Some(d) = duration.filter(|d| *d > 600.0) {
        return Err(format!("--duration must be at most 600 s, got {d}").into());
    }
    if let Some(n) = draws.filter(|n| !(1..=100_000).contains(n)) {
        return Err(format!("--draws must be 1..=100000, got {n}").into());
    }
    if speed.is_some() && scenario != Scenario::LwrExp2 {
        return Err("--speed is for `lwrd paper lwr-exp2`".into());
    }
    if shard.is_some() && !matches!(scenario, Scenario::Robustness | Scenario::Montecarlo) {
        return Err("--shard is for `lwrd paper robustness` and `lwrd paper montecarlo`".into());
    }
    if !shards.is_empty() && scenario != Scenario::Merge {
        return Err("shard folders are for `lwrd paper merge`".into());
    }
    let started = std::time::Instant::now();
    if let Some(Shards::MonteCarlo(parts)) = merged {
        report_montecarlo(&paper::MonteCarloDraws::merge(parts)?, &dir)?;
    } else if let Some(Shards::Robustness(parts)) = merged {
        report_robustness(&paper::robustness::Study::merge(parts)?, &dir)?;
    } else if scenario == Scenario::Robustness {
        let plan = paper::robustness::Plan {
            draws: draws.unwrap_or(200),
            seed,
            duration: duration.unwrap_or(12.0),
        };
        report_robustness(&paper::robustness::Study::run(&setup, plan, shard)?, &dir)?;
    } else if scenario == Scenario::Montecarlo {
        let plan = paper::MonteCarloPlan {
            draws: draws.unwrap_or(2000),
            seed,
            duration: duration.unwrap_or(6.0),
        };
        let progress = std::io::IsTerminal::is_terminal(&std::io::stderr());
        report_montecarlo(&paper::montecarlo(&setup, plan, shard, progress)?, &dir)?;
    } else {
        let report = match scenario {
            Scenario::Sim1 => {
                paper::Report::simulate("sim1", paper::sim1(&setup, duration.unwrap_or(10.0))?)?
            }
            Scenario::Sim2 => {
                paper::Report::simulate("sim2", paper::sim2(&setup, duration.unwrap_or(10.0))?)?
            }
            Scenario::Sim3 => {
                paper::Report::simulate("sim3", paper::sim3(&setup, duration.unwrap_or(10.0))?)?
            }
            Scenario::LwrExp1 => paper::Report::simulate(
                "lwr-exp1",
                paper::lwr_exp1(&setup, mismatch, duration.unwrap_or(12.0))?,
            )?,
            Scenario::LwrExp2 => paper::Report::simulate(
                "lwr-exp2",
                paper::lwr_exp2(
                    &setup,
                    mismatch,
                    duration.unwrap_or(13.0),
                    speed.unwrap_or(paper::LWR_EXP2_SPEED),
                )?,
            )?,
            Scenario::Montecarlo | Scenario::Robustness | Scenario::Merge => {
                unreachable!("handled above")
            }
        };
        paper::write_report(&report, &dir)?;
        print_summaries(report.summaries());
        print_window_peaks(&report.window_peaks());
    }
    println!("wrote {} in {:.1} s", dir.display(), started.elapsed().as_secs_f64());
    Ok(())
}
