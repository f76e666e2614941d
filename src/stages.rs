//! Stages: a pipeline as a list of steps (typed library calls: `pipeline::Step`), each stage reused when
//! it finished with the same steps (its marker file exists and `stages.json` recorded those steps, each
//! as the command line that does the same, which the caller writes), so a rerun picks up where a killed
//! one stopped. The demo and `coldforge experiment` run through it.

use crate::{Error, Result};
use serde::Serialize;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// Runs one step.
pub type StepRunner<'a, S> = dyn FnMut(&S) -> Result<()> + 'a;

/// A step as the coldforge command line that does the same (its arguments, without the program name).
pub type Describe<'a, S> = dyn Fn(&S) -> Vec<String> + 'a;

/// One stage as it ran (or was reused), for summaries and reports.
#[derive(Debug, Clone, Serialize)]
pub struct StageLog {
    /// Its name.
    pub name: String,
    /// What it does, in a sentence.
    #[serde(skip)]
    pub what: String,
    /// The commands, each as its arguments (without the program name).
    #[serde(serialize_with = "shell_lines")]
    pub commands: Vec<Vec<String>>,
    /// Seconds, or None when reused.
    pub seconds: Option<f64>,
}

fn shell_lines<S: serde::Serializer>(
    commands: &[Vec<String>],
    s: S,
) -> std::result::Result<S::Ok, S::Error> {
    s.collect_seq(commands.iter().map(|c| shell_line(c)))
}

/// A stage: what it runs, the file whose presence says it finished (written last), what to remove
/// before running it.
pub struct Stage<S> {
    /// Its name (unique in a pipeline).
    pub name: String,
    /// What it does, in a sentence.
    pub what: String,
    /// The file whose presence says it finished (written last by its last step).
    pub marker: PathBuf,
    /// What to remove before running it.
    pub clean: Vec<PathBuf>,
    /// Its steps.
    pub steps: Vec<S>,
}

/// Runs stages, reusing finished ones: a stage is finished when its marker exists and it ran with the
/// same steps; once a stage runs, every later one runs too.
pub struct Runner<'a, 'b, S> {
    run_step: &'a mut StepRunner<'b, S>,
    describe: &'a Describe<'b, S>,
    say: &'a dyn Fn(&str),
    fresh: bool,
    /// The stages so far.
    pub log: Vec<StageLog>,
    /// DIR/demo-stages.json: each finished stage's commands, so a stage whose commands changed (another
    /// --scale, --epochs …) runs again instead of being reused.
    record_path: PathBuf,
    record: BTreeMap<String, Vec<Vec<String>>>,
}

impl<'a, 'b, S> Runner<'a, 'b, S> {
    /// A runner whose record of finished stages is `record_path` (read unless `fresh`): each step run
    /// by `run_step` and recorded, logged and shown as `describe` writes it.
    pub fn new(
        run_step: &'a mut StepRunner<'b, S>,
        describe: &'a Describe<'b, S>,
        say: &'a dyn Fn(&str),
        fresh: bool,
        record_path: PathBuf,
    ) -> Runner<'a, 'b, S> {
        let record = match std::fs::read_to_string(&record_path) {
            Ok(text) if !fresh => serde_json::from_str(&text).unwrap_or_default(),
            _ => BTreeMap::new(),
        };
        Runner {
            run_step,
            describe,
            say,
            fresh,
            log: Vec::new(),
            record_path,
            record,
        }
    }

    /// Runs `stage` unless it is finished; whether it ran.
    ///
    /// # Errors
    /// A command fails (naming it); the record cannot be written.
    pub fn stage(&mut self, stage: Stage<S>) -> Result<bool> {
        let Stage {
            name,
            what,
            marker,
            clean,
            steps,
        } = stage;
        let commands: Vec<Vec<String>> = steps.iter().map(|s| (self.describe)(s)).collect();
        let same = self.record.get(&name) == Some(&commands);
        let ran = if !self.fresh && same && marker.exists() {
            (self.say)(&format!(
                "stage {name}: reusing {} (pass ⟨fresh⟩ to run it again)",
                marker.display()
            ));
            None
        } else {
            (self.say)(&format!("stage {name}: {what}"));
            let t = Instant::now();
            for p in &clean {
                remove(p)?;
            }
            for (step, c) in steps.iter().zip(&commands) {
                (self.say)(&format!("  $ {}", shell_line(c)));
                (self.run_step)(step)
                    .map_err(|e| e.context(format!("`{}` failed", shell_line(c))))?;
            }
            let s = t.elapsed().as_secs_f64();
            (self.say)(&format!("stage {name}: {s:.1} s"));
            self.fresh = true;
            self.record.insert(name.clone(), commands.clone());
            crate::files::write_json(&self.record_path, &self.record)?;
            Some(s)
        };
        self.log.push(StageLog {
            name,
            what,
            commands,
            seconds: ran,
        });
        Ok(ran.is_some())
    }
}

fn remove(p: &Path) -> Result<()> {
    let r = if p.is_dir() {
        std::fs::remove_dir_all(p)
    } else if p.exists() {
        std::fs::remove_file(p)
    } else {
        Ok(())
    };
    r.map_err(|e| Error::io(p, e))
}

/// A command line as a shell would take it (arguments quoted where needed).
pub fn shell_line(args: &[String]) -> String {
    let quote = |a: &String| {
        if !a.is_empty()
            && a.chars()
                .all(|c| c.is_ascii_alphanumeric() || "-_./=,:@%+".contains(c))
        {
            a.clone()
        } else {
            format!("'{}'", a.replace('\'', r"'\''"))
        }
    };
    std::iter::once("coldforge".to_string())
        .chain(args.iter().map(quote))
        .collect::<Vec<_>>()
        .join(" ")
}
