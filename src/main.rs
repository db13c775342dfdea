//! `nemf`: the command-line front end. Parsing is clap's (`cli::args`), each
//! subcommand one function in `cli/`; this file only turns the outcome into
//! an exit status: 0, or one `error: FILE:LINE: reason` line and 2.

mod cli;

use std::process::ExitCode;

use clap::Parser;

/// mimalloc reuses freed tensor buffers; glibc returned them to the OS and
/// page-faulted them back in on every op, which dominated training time.
#[global_allocator]
static GLOBAL: mimalloc::MiMalloc = mimalloc::MiMalloc;

/// `mi_option_purge_delay` (the same position in the v2 and v3 headers of
/// the mimalloc that libmimalloc-sys bundles; `MIMALLOC_PURGE_DELAY` sets
/// the same option from the environment).
const MI_OPTION_PURGE_DELAY: libmimalloc_sys::mi_option_t = 15;

/// Keeps freed memory with the process instead of handing it back to the OS
/// 10 ms after it is freed (mimalloc's default): an optimisation step or a
/// long decode frees and reallocates the same megabytes of buffers every few
/// milliseconds, and each hand-back meant the kernel zeroing fresh pages on
/// the next touch — 9 811 page faults and 10 % of a re-navigation's CPU time
/// (`perf`), 588 faults and 11 % less CPU time without. The process keeps
/// its peak heap (reused for later buffers) until it exits.
fn keep_freed_memory() {
    // SAFETY: sets one of mimalloc's integer options before the work
    // starts; mimalloc reads its options atomically, so setting one is safe
    // at any time, and -1 is the documented "never purge" value.
    unsafe { libmimalloc_sys::mi_option_set(MI_OPTION_PURGE_DELAY, -1) };
}

fn main() -> ExitCode {
    keep_freed_memory();
    let parsed = match cli::args::Cli::try_parse() {
        Ok(c) => c,
        // --help and --version.
        Err(e) if !e.use_stderr() => {
            let _ = e.print();
            return ExitCode::SUCCESS;
        }
        Err(e) => {
            eprintln!("error: {}", clap_one_line(&e));
            return ExitCode::from(2);
        }
    };
    // A forced vector path this CPU lacks is refused before any kernel runs.
    if let Err(e) = nemf::model::kernels::simd::select() {
        eprintln!("error: {e}");
        return ExitCode::from(2);
    }
    match cli::run(parsed.cmd, parsed.animation.as_deref()) {
        Ok(()) => ExitCode::SUCCESS,
        // A reader that closed the pipe (`nemf fk F | head`) is not an error.
        Err(e) if closed_pipe(&e) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {}", one_line(&e));
            ExitCode::from(2)
        }
    }
}

/// The error and its causes (`{:#}`) on one line, leaving out a cause whose
/// text the message already contains (library errors often quote their source).
fn one_line(e: &anyhow::Error) -> String {
    let mut msg = e.to_string();
    for cause in e.chain().skip(1) {
        let c = cause.to_string();
        if !msg.contains(&c) {
            msg.push_str(": ");
            msg.push_str(&c);
        }
    }
    // One printable line: line breaks become spaces, other control
    // characters (quoted from a damaged file) are escaped.
    nemf::escape_controls(&msg.replace('\n', " "))
}

fn closed_pipe(e: &anyhow::Error) -> bool {
    e.chain().any(|c| c.downcast_ref::<std::io::Error>().is_some_and(|io| io.kind() == std::io::ErrorKind::BrokenPipe))
}

/// clap's report without its "error: " prefix, usage hints and line breaks.
fn clap_one_line(e: &clap::Error) -> String {
    let text = e.render().to_string();
    let lines: Vec<&str> =
        text.lines().map(str::trim).filter(|l| !l.is_empty() && !l.starts_with("For more information") && !l.starts_with("Usage:")).collect();
    lines.join(" ").trim_start_matches("error: ").to_string()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn causes_join_on_one_line_without_repeats() {
        let io = std::io::Error::new(std::io::ErrorKind::NotFound, "no such file");
        let e = anyhow::Error::new(io).context("a.bvh:0: cannot read");
        assert_eq!(one_line(&e), "a.bvh:0: cannot read: no such file");
        let e = anyhow::anyhow!("x.bvh:3: bad\nline").context("x.bvh:3: bad\nline");
        assert_eq!(one_line(&e), "x.bvh:3: bad line");
    }

    #[test]
    fn a_closed_pipe_is_recognised_through_context() {
        let e = anyhow::Error::new(std::io::Error::from(std::io::ErrorKind::BrokenPipe)).context("writing");
        assert!(closed_pipe(&e));
        assert!(!closed_pipe(&anyhow::anyhow!("other")));
    }

    #[test]
    fn clap_errors_become_one_line_naming_the_option() {
        let e = cli::args::Cli::try_parse_from(["nemf", "eval", "inbetween", "--data", "d", "--mode", "sideways"]).err().expect("a bad --mode");
        let line = clap_one_line(&e);
        assert!(!line.contains('\n') && line.contains("--mode") && line.contains("sideways"), "{line}");
    }
}
