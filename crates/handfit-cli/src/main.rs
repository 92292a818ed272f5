//! `handfit`: track hand pose and shape in PNG silhouette sequences, synthesize test
//! sequences, evaluate tracks against truth, plot estimates with their ±2σ bands.
//!
//! Exit status: 0 on success, 1 on a failure (the one-line message names the file and the
//! cause), 2 on a usage error (clap's), 3 when the PNG stream of `handfit track -` ends
//! inside a frame (the track of the whole frames before it is written), 128 + the signal's number when SIGINT (130) or
//! SIGTERM (143) stopped a run (its partial outputs removed).

mod batch;
mod bench;
mod eval;
mod flags;
mod frames;
mod interrupt;
mod output;
mod overlay;
mod plot;
mod record;
mod sequences;
mod setup;
mod stage;
mod stream;
mod synth;
mod track;
mod tracking;

use std::process::ExitCode;

use clap::{Parser, Subcommand};

/// Hand pose and shape from monocular silhouettes with a constrained EKF (Shimada et al.).
///
/// Quick start:
///   handfit track fixtures/two_finger                   # writes handfit-out/two_finger/track.jsonl
///   handfit eval handfit-out/two_finger/track.jsonl fixtures/two_finger/truth.jsonl
///   handfit plot handfit-out/two_finger/track.jsonl --param r_0_3 --truth fixtures/two_finger/truth.jsonl --out r03.png
///   handfit synth --model two-finger --frames 40 --out my_seq
///   handfit bench fixtures/foreign                      # every sequence with truth below a folder, scored
///   handfit batch recordings/ --jobs 2 --out-dir tracks # every sequence below a folder, in parallel
///   ffmpeg -i video.mp4 -f image2pipe -vcodec png - | handfit track - --out run.jsonl
#[derive(Debug, Parser)]
#[command(name = "handfit", version, verbatim_doc_comment)]
struct Cli {
    /// More log messages on standard error: -v the pipeline's progress notes (info), -vv
    /// its decisions per frame (debug), -vvv everything (trace). Default: warnings only.
    #[arg(short, long, global = true, action = clap::ArgAction::Count, conflicts_with = "quiet")]
    verbose: u8,
    /// No log messages, not even warnings (errors are still reported).
    #[arg(short, long, global = true)]
    quiet: bool,
    #[command(subcommand)]
    command: Command,
}

/// The log level that `-v`/`--quiet` ask for: warnings by default.
fn log_level(verbose: u8, quiet: bool) -> log::LevelFilter {
    match (quiet, verbose) {
        (true, _) => log::LevelFilter::Off,
        (false, 0) => log::LevelFilter::Warn,
        (false, 1) => log::LevelFilter::Info,
        (false, 2) => log::LevelFilter::Debug,
        (false, _) => log::LevelFilter::Trace,
    }
}

#[derive(Debug, Subcommand)]
enum Command {
    Track(track::TrackArgs),
    Batch(batch::BatchArgs),
    Bench(bench::BenchArgs),
    Synth(synth::SynthArgs),
    Eval(eval::EvalArgs),
    Plot(plot::PlotArgs),
}

/// The error chain as one line: causes joined by ": ", multi-line messages (a TOML
/// parser's source excerpt) reduced to their text lines.
fn one_line(e: &anyhow::Error) -> String {
    let mut parts = Vec::new();
    for cause in e.chain() {
        for line in cause.to_string().lines() {
            let t = line.trim();
            let excerpt =
                t.starts_with('|') || t.split_once(" |").is_some_and(|(n, _)| n.chars().all(|c| c.is_ascii_digit()));
            if !t.is_empty() && !excerpt {
                parts.push(t.to_string());
            }
        }
    }
    parts.join(": ")
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    // The libraries log through `log`; only the binary decides where it goes (standard error).
    env_logger::Builder::new()
        .filter_level(log_level(cli.verbose, cli.quiet))
        .format_target(false)
        .format_timestamp(None)
        .init();
    let result = match &cli.command {
        Command::Batch(a) => batch::run(a),
        Command::Bench(a) => bench::run(a),
        Command::Eval(a) => eval::run(a),
        Command::Plot(a) => plot::run(a),
        Command::Synth(a) => synth::run(a),
        Command::Track(a) => track::run(a),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            let line = one_line(&e);
            // The library's setting names, said as the flags that set them.
            let line = if matches!(cli.command, Command::Track(_) | Command::Batch(_)) {
                flags::with_flag_names(&line)
            } else {
                line
            };
            eprintln!("error: {line}");
            if let Some(stop) = e.downcast_ref::<interrupt::Interrupted>() {
                ExitCode::from(stop.exit_status())
            } else if let Some(stopped) = e.downcast_ref::<stream::StreamStopped>() {
                ExitCode::from(stopped.stop.exit_status())
            } else if e.downcast_ref::<stream::StreamCut>().is_some() {
                ExitCode::from(stream::StreamCut::EXIT_STATUS)
            } else {
                ExitCode::from(1)
            }
        }
    }
}
