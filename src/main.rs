//! The `coldforge` binary: parse, dispatch, map errors to exit codes (0 ok, 1 error; a closed pipe is ok).

mod cli;
mod cmd;

use clap::Parser;
use std::process::ExitCode;

/// Tells glibc's allocator to keep freed memory: burn's CPU backend allocates and frees buffers of tens to
/// hundreds of MiB every training step, which glibc by default maps and unmaps each time (page faults,
/// page clearing and TLB shootdowns took half the step: docs/performance.md). Allocations up to 1 GiB
/// come from the heap, and up to 4 GiB of free heap stays mapped.
fn keep_freed_memory() {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    // SAFETY: mallopt only changes allocator tunables; it is called before any other thread exists.
    unsafe {
        libc::mallopt(libc::M_MMAP_THRESHOLD, 1 << 30);
        libc::mallopt(libc::M_TRIM_THRESHOLD, i32::MAX);
        libc::mallopt(libc::M_TOP_PAD, 256 << 20);
    }
}

fn main() -> ExitCode {
    keep_freed_memory();
    let cli = match cli::Cli::try_parse() {
        Ok(cli) => cli,
        Err(e) => {
            // --help and --version print to stdout and succeed; usage errors are user errors (exit 1).
            let code = if e.use_stderr() { 1 } else { 0 };
            let _ = e.print();
            return ExitCode::from(code);
        }
    };
    if let Some(n) = cli.global.threads {
        if n == 0 {
            eprintln!("coldforge: --threads must be at least 1");
            return ExitCode::from(1);
        }
        if let Err(e) = rayon::ThreadPoolBuilder::new()
            .num_threads(n)
            .build_global()
        {
            eprintln!("coldforge: cannot start {n} threads: {e}");
            return ExitCode::from(1);
        }
    }
    match cmd::run(&cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(err) => {
            let broken_pipe = err.chain().any(|c| {
                c.downcast_ref::<std::io::Error>()
                    .is_some_and(|io| io.kind() == std::io::ErrorKind::BrokenPipe)
            });
            if broken_pipe {
                return ExitCode::SUCCESS;
            }
            eprintln!("coldforge: {}", message(&err));
            ExitCode::from(1)
        }
    }
}

/// The error and its causes, `: `-joined like anyhow's `{:#}`, leaving out a cause that the message
/// before it already quotes (an I/O error names its file and its cause in one line).
fn message(err: &anyhow::Error) -> String {
    let mut text = String::new();
    for cause in err.chain() {
        let part = cause.to_string();
        if !text.contains(&part) {
            if !text.is_empty() {
                text.push_str(": ");
            }
            text.push_str(&part);
        }
    }
    text
}
