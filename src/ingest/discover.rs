//! Finding COLD sequence folders under a root: any folder whose name holds `seq<N>_<cond><K>` and that
//! has an `omni_cam/` folder, in the original layout, renamed, or inside a tar's nested top folder.

use crate::cold::SequenceId;
use std::path::{Path, PathBuf};

/// A sequence folder found on disk.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct FoundSequence {
    /// The folder (holding `omni_cam/`).
    pub dir: PathBuf,
    /// Its sequence id.
    pub id: SequenceId,
    /// Lab from the path (`cold-freiburg`), or empty.
    pub lab: String,
    /// Part from the path (`part_a`), or empty.
    pub part: String,
}

/// A problem met while walking: a folder that could not be read, or a sequence without `omni_cam/`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct WalkProblem {
    /// The path concerned.
    pub path: PathBuf,
    /// What went wrong.
    pub reason: String,
}

/// The labs COLD was recorded in, as its folders name them.
pub const LABS: [&str; 3] = ["cold-freiburg", "cold-saarbruecken", "cold-ljubljana"];
/// The parts of a lab.
pub const PARTS: [&str; 2] = ["part_a", "part_b"];

/// Lab and part from the components of `path` (the nearest component that names one wins).
pub fn lab_and_part(path: &Path) -> (String, String) {
    let mut lab = String::new();
    let mut part = String::new();
    for comp in path.components().rev() {
        let name = comp.as_os_str().to_string_lossy().to_lowercase();
        if lab.is_empty()
            && let Some(l) = LABS.iter().find(|l| name.contains(*l))
        {
            lab = l.to_string();
        }
        if part.is_empty()
            && let Some(p) = PARTS.iter().find(|p| name.contains(*p))
        {
            part = p.to_string();
        }
    }
    (lab, part)
}

/// Walks `root` (following symbolic links, in name order) and returns the sequences and the problems.
pub fn find_sequences(root: &Path) -> (Vec<FoundSequence>, Vec<WalkProblem>) {
    let mut found = Vec::new();
    let mut problems = Vec::new();
    // Folders named like a sequence but without omni_cam/: a problem unless a sequence lies beneath.
    let mut candidates: Vec<PathBuf> = Vec::new();
    let mut walk = walkdir::WalkDir::new(root)
        .follow_links(true)
        .sort_by_file_name()
        .into_iter();
    while let Some(entry) = walk.next() {
        let entry = match entry {
            Ok(e) => e,
            Err(e) => {
                let path = e
                    .path()
                    .map_or_else(|| root.to_path_buf(), Path::to_path_buf);
                let reason = match e.loop_ancestor() {
                    Some(a) => format!(
                        "symbolic link loop back to {}; fix or remove the link",
                        a.display()
                    ),
                    None => format!(
                        "cannot read: {}; check the permissions or the link",
                        e.io_error()
                            .map_or_else(|| e.to_string(), ToString::to_string)
                    ),
                };
                problems.push(WalkProblem { path, reason });
                continue;
            }
        };
        if !entry.file_type().is_dir() {
            continue;
        }
        let name = entry.file_name().to_string_lossy();
        if name == "omni_cam" || name == "std_cam" || name == "localization" || name == "odom_scans"
        {
            walk.skip_current_dir();
            continue;
        }
        let Some(id) = SequenceId::find_in(&name) else {
            continue;
        };
        let dir = entry.path().to_path_buf();
        if dir.join("omni_cam").is_dir() {
            let (lab, part) = lab_and_part(&dir);
            found.push(FoundSequence { dir, id, lab, part });
            walk.skip_current_dir();
        } else {
            candidates.push(dir);
        }
    }
    for c in candidates {
        if !found.iter().any(|f| f.dir.starts_with(&c)) {
            problems.push(WalkProblem {
                reason: "sequence folder without omni_cam/: its images were not found (expected <seq>/omni_cam/*.jpeg)".into(),
                path: c,
            });
        }
    }
    (found, problems)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lab_and_part_from_layouts() {
        assert_eq!(
            lab_and_part(Path::new("/d/cold-freiburg/part_a/seq2_cloudy3")),
            ("cold-freiburg".into(), "part_a".into())
        );
        assert_eq!(
            lab_and_part(Path::new("/d/cold-freiburg_part_a_seq2_cloudy3")),
            ("cold-freiburg".into(), "part_a".into())
        );
        assert_eq!(
            lab_and_part(Path::new("/d/fr_seq2_cloudy3")),
            (String::new(), String::new())
        );
    }

    #[test]
    fn finds_nested_and_renamed_sequences_and_reports_empty_ones() {
        let d = tempfile::tempdir().unwrap();
        let mk = |p: &str| std::fs::create_dir_all(d.path().join(p)).unwrap();
        mk("cold-freiburg/part_a/seq2_cloudy3/omni_cam");
        mk("seq1_night2.tar.d/seq1_night2/omni_cam");
        mk("fr_seq2_sunny1/omni_cam");
        mk("cold-freiburg/part_b/seq3_cloudy1/localization");
        let (found, problems) = find_sequences(d.path());
        let names: Vec<String> = found.iter().map(|f| f.id.to_string()).collect();
        assert_eq!(names, ["seq2_cloudy3", "seq2_sunny1", "seq1_night2"]);
        assert_eq!(found[0].lab, "cold-freiburg");
        assert_eq!(problems.len(), 1, "{problems:?}");
        assert!(
            problems[0].path.ends_with("seq3_cloudy1") && problems[0].reason.contains("omni_cam")
        );
    }
}
