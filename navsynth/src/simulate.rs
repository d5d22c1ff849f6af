//! `navsynth simulate`: one run or a Monte Carlo batch of a scenario through the model's
//! generated filter, with a summary on stdout and, with `--out`, CSV of every series and the
//! plots (PNG and SVG).

use std::path::{Path, PathBuf};

use indicatif::{ProgressBar, ProgressStyle};
use nav_sim::closed_loop::FilterClass;
use nav_sim::plots::{self, SparsityChart};

use crate::Io;

/// What `navsynth simulate` was asked for.
pub struct SimulateArgs<'a> {
    /// Model file.
    pub model: &'a Path,
    /// Scenario file.
    pub scenario: &'a Path,
    /// Seed of the (first) run.
    pub seed: Option<u64>,
    /// Monte Carlo runs.
    pub runs: usize,
    /// Seconds left out of the consistency verdict.
    pub settle_s: f64,
    /// Output directory.
    pub out: Option<PathBuf>,
}

/// A message for the user; printed as `error: ...`.
struct Refusal(String);

pub(crate) fn simulate(args: &SimulateArgs<'_>, io: &mut Io<'_>) -> i32 {
    match simulate_inner(args, io) {
        Ok(()) => 0,
        Err(Refusal(m)) => {
            let _ = writeln!(io.err, "error: {m}");
            1
        }
    }
}

fn simulate_inner(args: &SimulateArgs<'_>, io: &mut Io<'_>) -> Result<(), Refusal> {
    let model = match nav_model::load_model(args.model) {
        Ok(m) => m,
        Err(diags) => {
            return Err(Refusal(format!(
                "the model has errors:\n{}",
                diags.render(io.color)
            )))
        }
    };
    let Some(class) = FilterClass::from_model_name(&model.name) else {
        return Err(Refusal(format!(
            "model `{}` has no filter built into the simulator; the built-in ones are `navigation`, `tactical` and `mems` (models/*.ron); add another model to nav-sim/build.rs to simulate it",
            model.name
        )));
    };
    let names: Vec<&str> = model.states.iter().map(|s| s.name.as_str()).collect();
    if names != class.state_names() {
        return Err(Refusal(format!(
            "{} differs from the `{}` filter built into the simulator (its states changed); rebuild navsynth after editing a shipped model",
            args.model.display(),
            model.name
        )));
    }
    if model.fingerprint() != class.model_fingerprint() {
        return Err(Refusal(format!(
            "{} differs from the models/{}.ron the simulator's built-in `{}` filter was generated from (edited since navsynth was built: the simulated sensors would follow the file, the filter would not); rebuild navsynth (`cargo build --release -p navsynth`) to simulate it",
            args.model.display(),
            model.name,
            model.name
        )));
    }
    if args.runs == 0 {
        return Err(Refusal("--runs must be at least 1".into()));
    }
    if !(args.settle_s.is_finite() && args.settle_s >= 0.0) {
        return Err(Refusal(format!(
            "--settle {} s: give a time >= 0",
            args.settle_s
        )));
    }
    let scenario = nav_sim::Scenario::load(args.scenario)
        .map_err(|e| Refusal(format!("{}: {e}", args.scenario.display())))?;
    let profile = nav_sim::SensorProfile::from_model(&model).map_err(|e| Refusal(e.to_string()))?;
    let seed = args.seed.unwrap_or(scenario.seed);
    let bar = ProgressBar::new(args.runs as u64).with_style(
        ProgressStyle::with_template("{spinner} {msg} [{bar:30}] {pos}/{len} runs, {elapsed}")
            .map_err(|e| Refusal(format!("progress bar: {e}")))?
            .progress_chars("=> "),
    );
    bar.set_message(format!("flying `{}`", scenario.name));
    bar.enable_steady_tick(std::time::Duration::from_millis(200));
    let started = std::time::Instant::now();
    let batch =
        nav_sim::monte_carlo::run_batch(class, &scenario, &profile, args.runs, seed, &|| {
            bar.inc(1)
        });
    bar.finish_and_clear();
    let batch = batch
        .map_err(|e| Refusal(format!("simulation failed: {e}")))?
        .with_settle_time(args.settle_s);
    let first = &batch.runs[0];
    let _ = writeln!(
        io.out,
        "simulated `{}` with model `{}`: {} run(s) from seed {seed} in {:.1} s\n",
        scenario.name,
        model.name,
        args.runs,
        started.elapsed().as_secs_f64()
    );
    let _ = writeln!(io.out, "run with seed {seed}:");
    let _ = write!(io.out, "{}", first.summary());
    if args.runs > 1 {
        let summary = batch.summary().map_err(|e| Refusal(e.to_string()))?;
        let _ = write!(io.out, "\nMonte Carlo batch:\n{summary}");
    }
    let Some(dir) = &args.out else {
        return Ok(());
    };
    let write = |name: &str, text: &str| -> Result<PathBuf, Refusal> {
        let path = dir.join(name);
        std::fs::create_dir_all(dir)
            .and_then(|()| std::fs::write(&path, text))
            .map_err(|e| Refusal(format!("cannot write {}: {e}", path.display())))?;
        Ok(path)
    };
    let mut written = vec![write("samples.csv", &first.csv())?];
    if args.runs > 1 {
        let csv = batch.csv().map_err(|e| Refusal(e.to_string()))?;
        written.push(write("batch.csv", &csv)?);
    }
    let title = format!("{} / {}", model.name, scenario.name);
    let plot_err = |e: nav_sim::SimError| Refusal(e.to_string());
    let mut charts = plots::run_charts(first, &title).map_err(plot_err)?;
    if args.runs > 1 {
        charts.extend(plots::batch_charts(&batch, &title).map_err(plot_err)?);
    }
    written.extend(plots::write_charts(&charts, dir).map_err(plot_err)?);
    for (name, chart) in sparsity_charts(&model)? {
        written.extend(plots::write_sparsity_chart(&chart, &dir.join(name)).map_err(plot_err)?);
    }
    let _ = writeln!(io.out);
    for p in written {
        let _ = writeln!(io.out, "wrote {}", p.display());
    }
    Ok(())
}

/// The structural patterns of F, of all measurement rows H stacked, and of P.
fn sparsity_charts(
    model: &nav_model::Model,
) -> Result<Vec<(&'static str, SparsityChart)>, Refusal> {
    let synthesis = nav_synth::synthesize(model, &nav_synth::SynthOptions::default())
        .map_err(|e| Refusal(format!("synthesis for the sparsity plots failed: {e}")))?;
    let s = &synthesis.structure;
    let n = synthesis.n;
    let cells = |p: &nav_synth::structure::Pattern| -> Vec<bool> {
        (0..p.rows())
            .flat_map(|i| (0..p.cols()).map(move |j| p.get(i, j)))
            .collect()
    };
    let h_rows: usize = s.h.iter().map(|h| h.rows()).sum();
    let chart = |title: String, rows: usize, cells: Vec<bool>| SparsityChart {
        title,
        rows,
        cols: n,
        cells,
    };
    Ok(vec![
        (
            "sparsity_f",
            chart(format!("F of {}", model.name), n, cells(&s.f)),
        ),
        (
            "sparsity_h",
            chart(
                format!("H of {} (all measurements)", model.name),
                h_rows,
                s.h.iter().flat_map(cells).collect(),
            ),
        ),
        (
            "sparsity_p",
            chart(format!("P of {}", model.name), n, cells(&s.p)),
        ),
    ])
}
