//! How long work reports how far it got. The library calls a [`Progress`]; the binary draws bars from it
//! (`src/cli/progress.rs`), and library callers and tests that want nothing pass [`Silent`].

/// Receives the progress of long work: a task is started with its size, advanced item by item, finished.
/// Calls may come from several threads at once.
pub trait Progress: Sync {
    /// A new task called `what`, of `total` items.
    fn start(&self, what: &str, total: u64) {
        let _ = (what, total);
    }
    /// `n` more items of the current task are done.
    fn advance(&self, n: u64) {
        let _ = n;
    }
    /// The current task is done.
    fn finish(&self) {}
}

/// Progress that goes nowhere.
#[derive(Debug, Clone, Copy, Default)]
pub struct Silent;

impl Progress for Silent {}
