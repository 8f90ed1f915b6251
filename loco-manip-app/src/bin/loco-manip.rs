//! The `loco-manip` command line (SCENARIOS.md): run, compare, sweep, check, push, demo.
//!
//! Exit status: 0 when the command completed (whether or not a goal was reached), 2 on bad
//! input (with a message naming the file, the key and the reason), 1 on a run whose simulation
//! diverged or on an internal failure.

use std::io::IsTerminal;
use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Parser, Subcommand};
use loco_manip_app::cli;
use loco_manip_app::closed_loop::RunOptions;

#[derive(Parser)]
#[command(
    name = "loco-manip",
    version,
    about = "Adaptive safety-critical collaborative loco-manipulation: run, compare and sweep scenarios"
)]
struct Args {
    #[command(subcommand)]
    command: Command,
}

// The doc comments are the commands' `--help` text, where `DIR/<name>/` reads as meant.
#[allow(rustdoc::invalid_html_tags)]
#[derive(Subcommand)]
enum Command {
    /// Run one scenario; writes summary.json, trajectory.csv and figures into DIR/<name>/.
    Run {
        /// Scenario file (TOML).
        file: PathBuf,
        /// Output directory.
        #[arg(long, default_value = "out")]
        out: PathBuf,
        /// No progress bar.
        #[arg(long)]
        quiet: bool,
        /// Override a scenario key, e.g. --set object.mass_kg=9 (repeatable).
        #[arg(long = "set", value_name = "KEY=VALUE")]
        set: Vec<String>,
        /// Planner threads (default: 2 on a machine with at least 2 cores, else 1; the run is
        /// the same bits with any number).
        #[arg(long, value_parser = clap::value_parser!(u16).range(1..=16))]
        threads: Option<u16>,
    },
    /// Run several scenarios and overlay them (figures, comparison.json, a table).
    Compare {
        /// Scenario files (TOML), at least two.
        #[arg(required = true, num_args = 1..)]
        files: Vec<PathBuf>,
        /// Output directory.
        #[arg(long, default_value = "out")]
        out: PathBuf,
        /// No progress bars.
        #[arg(long)]
        quiet: bool,
        /// Planner threads (default: 2 on a machine with at least 2 cores, else 1; the run is
        /// the same bits with any number).
        #[arg(long, value_parser = clap::value_parser!(u16).range(1..=16))]
        threads: Option<u16>,
    },
    /// Grid (or random) sweep over scenario keys, in parallel; writes sweep.csv.
    Sweep {
        /// Scenario file (TOML).
        file: PathBuf,
        /// Swept key as KEY=LO:HI:N (repeatable), e.g. object.mass_kg=6:10:5.
        #[arg(long = "set", value_name = "KEY=LO:HI:N", required = true)]
        set: Vec<String>,
        /// Random samples (uniform in each range) instead of the grid.
        #[arg(long)]
        samples: Option<usize>,
        /// Parallel runs (default: the number of cores).
        #[arg(long)]
        jobs: Option<usize>,
        /// Output directory.
        #[arg(long, default_value = "out")]
        out: PathBuf,
    },
    /// Validate scenarios and print what each would run, with warnings.
    Check {
        /// Scenario files (TOML); each is checked, and the exit status is 2 if any is invalid.
        #[arg(required = true)]
        files: Vec<PathBuf>,
    },
    /// Open-loop pushes on the object alone; writes DIR/<name>/trajectory.csv at 100 Hz.
    Push {
        /// Push file (TOML).
        file: PathBuf,
        /// Output directory.
        #[arg(long, default_value = "out")]
        out: PathBuf,
    },
    /// Run the embedded default scenario (the paper's adaptive comparison, Fig. 5).
    Demo {
        /// Output directory.
        #[arg(long, default_value = "out")]
        out: PathBuf,
        /// No progress bar.
        #[arg(long)]
        quiet: bool,
        /// Planner threads (default: 2 on a machine with at least 2 cores, else 1; the run is
        /// the same bits with any number).
        #[arg(long, value_parser = clap::value_parser!(u16).range(1..=16))]
        threads: Option<u16>,
    },
}

fn options(quiet: bool, threads: Option<u16>) -> RunOptions {
    RunOptions {
        progress: !quiet && std::io::stderr().is_terminal(),
        threads: threads.map_or_else(cli::default_threads, usize::from),
    }
}

fn main() -> ExitCode {
    let args = Args::parse();
    let result = match args.command {
        Command::Run {
            file,
            out,
            quiet,
            set,
            threads,
        } => cli::run(&file, &out, &set, options(quiet, threads)),
        Command::Compare {
            files,
            out,
            quiet,
            threads,
        } => cli::compare(&files, &out, options(quiet, threads)),
        Command::Sweep {
            file,
            set,
            samples,
            jobs,
            out,
        } => cli::sweep(&file, &set, samples, jobs, &out),
        Command::Check { files } => cli::check_all(&files),
        Command::Push { file, out } => cli::push(&file, &out),
        Command::Demo {
            out,
            quiet,
            threads,
        } => cli::demo(&out, options(quiet, threads)),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("loco-manip: {e}");
            ExitCode::from(e.exit_code())
        }
    }
}
