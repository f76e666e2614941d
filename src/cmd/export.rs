//! `coldforge export`: a trained run's branch as safetensors for PyTorch.

use crate::cli::{GlobalArgs, print_json};
use clap::Args;
use std::path::PathBuf;

/// Export a trained model for PyTorch: its weights as NAME.safetensors (PyTorch's conventions: linear
/// weights [out, in], batch norm's weight/bias/running_mean/running_var) and NAME.json beside it (the
/// architecture: extractor ops, pool, head, input size, normalisation), which `coldforge.load_torch`
/// rebuilds as a torch.nn.Module giving the same descriptors.
#[derive(Debug, Args)]
#[command(
    after_help = "Examples:\n  coldforge export --model runs/simple2 --out simple2.safetensors\n  python -c 'import coldforge; net = coldforge.load_torch(\"simple2.safetensors\")'\n\nThe architecture file: schemas/export.schema.json, docs/python.md."
)]
pub struct ExportArgs {
    /// The run folder of `coldforge train`.
    #[arg(long, value_name = "RUNDIR")]
    pub model: PathBuf,
    /// Export the weights of this epoch's checkpoint (0: the initial weights) instead of the newest.
    #[arg(long, value_name = "N")]
    pub epoch: Option<usize>,
    /// The safetensors file to write (the architecture goes beside it, NAME.json).
    #[arg(long, value_name = "FILE.safetensors")]
    pub out: PathBuf,
}

/// Runs `export`.
pub fn run(args: &ExportArgs, global: &GlobalArgs) -> anyhow::Result<()> {
    let exported = coldforge::train::export::export(&args.model, args.epoch, &args.out)?;
    if global.json {
        return print_json(&exported);
    }
    let a = &exported.architecture;
    global.say(&format!(
        "export: {} ({}, input {}x{}, head {:?}) → {} ({} tensors, {} values) + {}",
        args.model.display(),
        a.arch,
        a.input[0],
        a.input[1],
        a.head,
        exported.model.display(),
        a.tensors.len(),
        exported.values,
        exported.architecture_file.display()
    ));
    Ok(())
}
