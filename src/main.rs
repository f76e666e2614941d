//! The `coldforge` binary: parse, dispatch, map errors to exit codes (0 ok, 1 error, 2 usage error, 3
//! damage found by `verify`; a closed pipe is ok).
//! `cli` is its contact with the library (argument shapes, progress bars, JSON output), `cmd` one file per
//! subcommand.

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

/// Makes burn's default device the CPU in a build with a GPU backend. burn's own default would be the
/// GPU there, and it creates a resumed optimizer state on its default device before moving it: a CPU run
/// on a machine without that GPU would fail. GPUs are used only where `--device` names one. A
/// `BURN_DEVICE` the user set is kept.
fn default_device_is_the_cpu() {
    #[cfg(any(feature = "cuda", feature = "wgpu"))]
    if std::env::var_os("BURN_DEVICE").is_none() {
        // SAFETY: called first in main, before any other thread exists to read the environment.
        unsafe { std::env::set_var("BURN_DEVICE", coldforge::train::backend::NAME) };
    }
}

fn main() -> ExitCode {
    keep_freed_memory();
    default_device_is_the_cpu();
    let cli = match cli::Cli::try_parse() {
        Ok(cli) => cli,
        Err(e) => {
            // --help and --version print to stdout and succeed; usage errors exit 2 (clap's convention).
            let code = if e.use_stderr() { cli::EXIT_USAGE } else { 0 };
            let _ = e.print();
            return ExitCode::from(code);
        }
    };
    if let Some(n) = cli.global.threads {
        if n == 0 {
            eprintln!("coldforge: --threads must be at least 1");
            return ExitCode::from(cli::EXIT_USAGE);
        }
        if let Err(e) = rayon::ThreadPoolBuilder::new()
            .num_threads(n)
            .build_global()
        {
            eprintln!("coldforge: cannot start {n} threads: {e}");
            return ExitCode::from(1);
        }
    }
    quiet_on_closed_stdout();
    let result = match std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| cmd::run(&cli))) {
        Ok(result) => result,
        Err(payload) if is_closed_stdout(&*payload) => return ExitCode::SUCCESS,
        Err(payload) => std::panic::resume_unwind(payload),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(err) if is_broken_pipe(&err) => ExitCode::SUCCESS,
        Err(err) => {
            eprintln!("coldforge: {}", cli::error_message(&err));
            let code = err.downcast_ref::<cli::Exit>().map_or(1, |e| e.code);
            ExitCode::from(code)
        }
    }
}

/// `println!` panics when stdout is a pipe whose reader has gone (`coldforge … | head`). That is no
/// failure — the command's own output was cut short by the user — so the panic's message is not shown
/// and `main` ends the command with exit 0, as for a closed pipe returned as an error. Other panics
/// keep the default report.
fn quiet_on_closed_stdout() {
    let default = std::panic::take_hook();
    std::panic::set_hook(Box::new(move |info| {
        if !is_closed_stdout(info.payload()) {
            default(info);
        }
    }));
}

/// Whether a panic's payload is `println!`'s report of a closed stdout pipe.
fn is_closed_stdout(payload: &(dyn std::any::Any + Send)) -> bool {
    coldforge::error::panic_message(payload)
        .is_some_and(|m| m.starts_with("failed printing to stdout") && m.contains("Broken pipe"))
}

/// Whether the error is a closed stdout pipe (`coldforge … | head`), which is no failure.
fn is_broken_pipe(err: &anyhow::Error) -> bool {
    err.chain().any(|c| {
        let io = c.downcast_ref::<std::io::Error>().or_else(|| {
            c.downcast_ref::<coldforge::Error>()
                .and_then(coldforge::Error::io_error)
        });
        io.is_some_and(|io| io.kind() == std::io::ErrorKind::BrokenPipe)
    })
}
