//! Manifests: the CSV files that describe frames, rooms and sets (`docs/manifests.md`,
//! `schemas/frames.schema.json`). Readers check every field and name the file, row and column of a
//! problem; writers write atomically.

use crate::cold::Condition;
use crate::{Error, Result};
use std::collections::HashMap;
use std::path::{Path, PathBuf};

/// The columns of a frames manifest, in order. Set manifests add `set`.
pub const FRAME_COLUMNS: [&str; 14] = [
    "key",
    "lab",
    "part",
    "seq",
    "condition",
    "repeat",
    "file",
    "time",
    "x",
    "y",
    "yaw",
    "room",
    "width",
    "height",
];

/// One frame: where it is, when and where it was taken, and its room.
#[derive(Debug, Clone, PartialEq)]
pub struct FrameRecord {
    /// Unique, stable key, `[a-z0-9_-]` only (e.g. `fr-a-seq2-cloudy3-01234`).
    pub key: String,
    /// Lab folder (`cold-freiburg`), or empty when the path does not say.
    pub lab: String,
    /// Part folder (`part_a`), or empty.
    pub part: String,
    /// Sequence name (`seq2_cloudy3`).
    pub seq: String,
    /// Lighting condition.
    pub condition: Condition,
    /// Repeat number of the condition (the 3 of `cloudy3`).
    pub repeat: u32,
    /// The image, relative to the manifest's folder (or absolute). Keeps the original COLD file name.
    pub file: String,
    /// Capture time, µs since the Unix epoch (written as seconds with 6 decimals).
    pub time_us: i64,
    /// x (m).
    pub x: f64,
    /// y (m).
    pub y: f64,
    /// Heading (rad).
    pub yaw: f64,
    /// Room label.
    pub room: String,
    /// Image width (pixels).
    pub width: u32,
    /// Image height (pixels).
    pub height: u32,
}

/// The longest key: a sample's tar members are `KEY-vNNN.json` and the like, and a ustar header holds a
/// name of at most 100 bytes (80 leaves room for variant numbers of up to 8 digits and the extension).
pub const MAX_KEY_BYTES: usize = 80;

/// What a key must be, for errors.
pub const KEY_RULE: &str = "a key of [a-z0-9_-] only, not empty, at most 80 bytes";

/// Whether `key` is a valid sample key: non-empty, `[a-z0-9_-]` only, at most [`MAX_KEY_BYTES`].
pub fn is_valid_key(key: &str) -> bool {
    !key.is_empty()
        && key.len() <= MAX_KEY_BYTES
        && key
            .bytes()
            .all(|b| b.is_ascii_lowercase() || b.is_ascii_digit() || b == b'_' || b == b'-')
}

/// Formats µs since the epoch as seconds with exactly 6 decimals.
pub fn format_time(time_us: i64) -> String {
    let sign = if time_us < 0 { "-" } else { "" };
    let t = time_us.unsigned_abs();
    format!("{sign}{}.{:06}", t / 1_000_000, t % 1_000_000)
}

/// Parses seconds with up to 6 decimals into µs, exactly.
pub fn parse_time(text: &str) -> Option<i64> {
    let (neg, body) = match text.strip_prefix('-') {
        Some(rest) => (true, rest),
        None => (false, text),
    };
    let (int, frac) = body.split_once('.').unwrap_or((body, ""));
    if int.is_empty()
        || !int.bytes().all(|b| b.is_ascii_digit())
        || frac.len() > 6
        || !frac.bytes().all(|b| b.is_ascii_digit())
    {
        return None;
    }
    let v = int
        .parse::<i64>()
        .ok()?
        .checked_mul(1_000_000)?
        .checked_add(format!("{frac:0<6}").parse::<i64>().ok()?)?;
    Some(if neg { -v } else { v })
}

impl FrameRecord {
    /// The row's fields in [`FRAME_COLUMNS`] order. Floats use the shortest text that reads back exactly.
    pub fn to_row(&self) -> [String; 14] {
        [
            self.key.clone(),
            self.lab.clone(),
            self.part.clone(),
            self.seq.clone(),
            self.condition.to_string(),
            self.repeat.to_string(),
            self.file.clone(),
            format_time(self.time_us),
            self.x.to_string(),
            self.y.to_string(),
            self.yaw.to_string(),
            self.room.clone(),
            self.width.to_string(),
            self.height.to_string(),
        ]
    }
}

/// A CSV table read whole: its header positions, its rows with their line numbers.
pub struct Table {
    path: std::path::PathBuf,
    columns: HashMap<String, usize>,
    rows: Vec<(u64, csv::StringRecord)>,
}

impl Table {
    /// Reads `path`, requiring the `required` columns (others are allowed and ignored).
    ///
    /// # Errors
    /// Unreadable file, bad CSV (with its line), a missing column.
    pub fn read(path: &Path, required: &[&str]) -> Result<Table> {
        let file = std::fs::File::open(path).map_err(|e| Error::io(path, e))?;
        Table::from_reader(path, std::io::BufReader::new(file), required)
    }

    /// Reads a table from `input`, naming `path` in its errors (the fuzz targets' entry point).
    ///
    /// # Errors
    /// Bad CSV (with its line), a missing column.
    pub fn from_reader(path: &Path, input: impl std::io::Read, required: &[&str]) -> Result<Table> {
        let mut reader = csv::ReaderBuilder::new()
            .has_headers(true)
            .from_reader(input);
        let headers = reader.headers().map_err(|e| csv_error(path, &e))?.clone();
        let columns: HashMap<String, usize> = headers
            .iter()
            .enumerate()
            .map(|(i, h)| (h.trim_start_matches('\u{feff}').to_string(), i))
            .collect();
        if let Some(missing) = required.iter().find(|c| !columns.contains_key(**c)) {
            return Err(Error::format(
                path,
                Some(1),
                format!(
                    "missing column `{missing}` (the header must name: {})",
                    required.join(", ")
                ),
            ));
        }
        let mut rows = Vec::new();
        for rec in reader.records() {
            let rec = rec.map_err(|e| csv_error(path, &e))?;
            let line = rec.position().map_or(0, |p| p.line());
            rows.push((line, rec));
        }
        Ok(Table {
            path: path.to_path_buf(),
            columns,
            rows,
        })
    }

    /// Number of data rows.
    pub fn len(&self) -> usize {
        self.rows.len()
    }

    /// Whether there are no data rows.
    pub fn is_empty(&self) -> bool {
        self.rows.is_empty()
    }

    /// Whether the table has a column.
    pub fn has_column(&self, name: &str) -> bool {
        self.columns.contains_key(name)
    }

    /// The field `column` of data row `row` (0-based), as text.
    pub fn text(&self, row: usize, column: &str) -> &str {
        self.columns
            .get(column)
            .and_then(|&i| self.rows[row].1.get(i))
            .unwrap_or("")
    }

    /// The CSV line of data row `row`.
    pub fn line(&self, row: usize) -> u64 {
        self.rows[row].0
    }

    /// An error about field `column` of row `row`.
    pub fn field_error(&self, row: usize, column: &str, what: &str) -> Error {
        Error::format(
            &self.path,
            Some(self.line(row)),
            format!(
                "column `{column}`: {what} (found `{}`)",
                self.text(row, column)
            ),
        )
    }

    /// Parses field `column` of row `row` with `parse`, or names the row and field.
    pub fn parse<T>(
        &self,
        row: usize,
        column: &str,
        expected: &str,
        parse: impl FnOnce(&str) -> Option<T>,
    ) -> Result<T> {
        parse(self.text(row, column))
            .ok_or_else(|| self.field_error(row, column, &format!("expected {expected}")))
    }

    /// Row `row` as a frame record, every field checked.
    ///
    /// # Errors
    /// A [`Error::Format`] naming the file, line and column.
    pub fn frame(&self, row: usize) -> Result<FrameRecord> {
        let key = self.text(row, "key");
        if !is_valid_key(key) {
            return Err(self.field_error(row, "key", KEY_RULE));
        }
        let condition = self.parse(row, "condition", "cloudy, night or sunny", |t| {
            Condition::ALL.into_iter().find(|c| c.as_str() == t)
        })?;
        let finite = |t: &str| t.parse::<f64>().ok().filter(|v| v.is_finite());
        let nonempty = |t: &str| Some(t.to_string()).filter(|s| !s.is_empty());
        Ok(FrameRecord {
            key: key.to_string(),
            lab: self.text(row, "lab").to_string(),
            part: self.text(row, "part").to_string(),
            seq: self.parse(row, "seq", "a sequence name like seq2_cloudy3", nonempty)?,
            condition,
            repeat: self.parse(row, "repeat", "a whole number", |t| t.parse().ok())?,
            file: self.parse(row, "file", "an image path", nonempty)?,
            time_us: self.parse(row, "time", "seconds with at most 6 decimals", parse_time)?,
            x: self.parse(row, "x", "a finite number (m)", finite)?,
            y: self.parse(row, "y", "a finite number (m)", finite)?,
            yaw: self.parse(row, "yaw", "a finite number (rad)", finite)?,
            room: self.parse(row, "room", "a room label", nonempty)?,
            width: self.parse(row, "width", "a positive whole number", |t| {
                t.parse().ok().filter(|&v: &u32| v > 0)
            })?,
            height: self.parse(row, "height", "a positive whole number", |t| {
                t.parse().ok().filter(|&v: &u32| v > 0)
            })?,
        })
    }
}

/// Reads a frames (or set) manifest: every row checked, keys unique.
///
/// # Errors
/// The first problem, naming the file, line and column.
pub fn read_frames(path: &Path) -> Result<Vec<FrameRecord>> {
    frames_of(&Table::read(path, &FRAME_COLUMNS)?)
}

/// Every row of a table read with [`FRAME_COLUMNS`] as a frame record, keys unique.
///
/// # Errors
/// The first problem, naming the file, line and column.
pub fn frames_of(table: &Table) -> Result<Vec<FrameRecord>> {
    let mut seen: HashMap<String, u64> = HashMap::with_capacity(table.len());
    (0..table.len())
        .map(|row| {
            let frame = table.frame(row)?;
            if let Some(first) = seen.insert(frame.key.clone(), table.line(row)) {
                return Err(table.field_error(
                    row,
                    "key",
                    &format!("duplicate key, first on line {first}"),
                ));
            }
            Ok(frame)
        })
        .collect()
}

/// The key, room and position of every row of a table with `key`, `room`, `x` and `y` columns (a frames,
/// set or panorama manifest, or `sources.csv`): what the pair sampler and localization read.
///
/// # Errors
/// A bad key, an empty room, a coordinate that is not a finite number (naming the line and column).
pub fn labelled_rows(table: &Table) -> Result<Vec<(String, String, f64, f64)>> {
    let finite = |t: &str| t.parse::<f64>().ok().filter(|v| v.is_finite());
    (0..table.len())
        .map(|row| {
            let key = table.text(row, "key");
            if !is_valid_key(key) {
                return Err(table.field_error(row, "key", KEY_RULE));
            }
            let room = table.parse(row, "room", "a room label", |t| {
                Some(t.to_string()).filter(|s| !s.is_empty())
            })?;
            let x = table.parse(row, "x", "a finite number (m)", finite)?;
            let y = table.parse(row, "y", "a finite number (m)", finite)?;
            Ok((key.to_string(), room, x, y))
        })
        .collect()
}

/// How `path` is written in the manifests: relative to the manifests' folder where possible.
pub fn manifest_path(path: &Path, manifest_dir: &Path) -> String {
    let abs = normalize(&std::path::absolute(path).unwrap_or_else(|_| path.to_path_buf()));
    let base = normalize(
        &std::path::absolute(manifest_dir).unwrap_or_else(|_| manifest_dir.to_path_buf()),
    );
    pathdiff::diff_paths(&abs, &base)
        .unwrap_or(abs)
        .to_string_lossy()
        .replace('\\', "/")
}

/// Removes `.` and `..` components lexically (without touching the disk or following links).
fn normalize(path: &Path) -> PathBuf {
    let mut out = PathBuf::new();
    for c in path.components() {
        match c {
            std::path::Component::CurDir => {}
            std::path::Component::ParentDir => {
                out.pop();
            }
            other => out.push(other),
        }
    }
    out
}

/// `frame` with its `file` re-expressed relative to `to_dir`, given that it was relative to `from_dir`.
pub fn rebase(frame: &FrameRecord, from_dir: &Path, to_dir: &Path) -> FrameRecord {
    let mut f = frame.clone();
    f.file = manifest_path(&resolve(&frame.file, from_dir), to_dir);
    f
}

/// The path of a manifest's `file` entry, given the manifest's folder.
pub fn resolve(file: &str, manifest_dir: &Path) -> std::path::PathBuf {
    let p = Path::new(file);
    if p.is_absolute() {
        p.to_path_buf()
    } else {
        manifest_dir.join(p)
    }
}

fn csv_error(path: &Path, e: &csv::Error) -> Error {
    let line = e.position().map(|p| p.line());
    Error::format(path, line, format!("not valid CSV: {e}"))
}

/// Writes a CSV with `header` and `rows` atomically (a temporary file renamed into place).
///
/// # Errors
/// Any write failure, naming the file.
pub fn write_csv<R, I>(path: &Path, header: &[&str], rows: I) -> Result<()>
where
    R: IntoIterator,
    R::Item: AsRef<[u8]>,
    I: IntoIterator<Item = R>,
{
    let out = crate::files::AtomicFile::create(path)?;
    let tmp = out.temp_path().to_path_buf();
    let mut w = csv::Writer::from_writer(std::io::BufWriter::new(out.file()));
    let io = |e: csv::Error| Error::format(&tmp, None, format!("cannot write: {e}"));
    w.write_record(header).map_err(io)?;
    for row in rows {
        w.write_record(row).map_err(io)?;
    }
    w.flush().map_err(|e| Error::io(&tmp, e))?;
    drop(w);
    out.commit()
}

/// Writes frames (with an optional trailing `set` column) to `path`.
///
/// # Errors
/// Any write failure.
pub fn write_frames(path: &Path, frames: &[FrameRecord], set: Option<&str>) -> Result<()> {
    match set {
        Some(s) => write_frames_extra(path, frames, &["set"], |_| vec![s.to_string()]),
        None => write_frames_extra(path, frames, &[], |_| Vec::new()),
    }
}

/// Writes frames with extra trailing columns, `extra(i)` giving row i's values.
///
/// # Errors
/// Any write failure.
pub fn write_frames_extra(
    path: &Path,
    frames: &[FrameRecord],
    columns: &[&str],
    extra: impl Fn(usize) -> Vec<String>,
) -> Result<()> {
    let mut header: Vec<&str> = FRAME_COLUMNS.to_vec();
    header.extend_from_slice(columns);
    write_csv(
        path,
        &header,
        frames.iter().enumerate().map(|(i, f)| {
            let mut row: Vec<String> = f.to_row().into();
            row.extend(extra(i));
            row
        }),
    )
}

/// Reads a frames manifest and the text of some optional extra columns (empty where absent).
///
/// # Errors
/// As [`read_frames`].
pub fn read_frames_with(
    path: &Path,
    extra: &[&str],
) -> Result<(Vec<FrameRecord>, Vec<Vec<String>>)> {
    let frames = read_frames(path)?;
    let table = Table::read(path, &FRAME_COLUMNS)?;
    let values = (0..table.len())
        .map(|row| {
            extra
                .iter()
                .map(|c| table.text(row, c).to_string())
                .collect()
        })
        .collect();
    Ok((frames, values))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn frame() -> FrameRecord {
        FrameRecord {
            key: "fr-a-seq2-cloudy3-00007".into(),
            lab: "cold-freiburg".into(),
            part: "part_a".into(),
            seq: "seq2_cloudy3".into(),
            condition: Condition::Cloudy,
            repeat: 3,
            file: "data/with,comma \"q\".jpeg".into(),
            time_us: 1_152_904_768_768_371,
            x: -8.640943,
            y: 2.861793,
            yaw: -0.209387,
            room: "CR-A".into(),
            width: 640,
            height: 480,
        }
    }

    #[test]
    fn frames_round_trip_exactly_through_csv() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("frames.csv");
        let mut b = frame();
        b.key = "fr-a-seq2-cloudy3-00008".into();
        b.x = 0.1 + 0.2;
        write_frames(&path, &[frame(), b.clone()], None).unwrap();
        assert_eq!(read_frames(&path).unwrap(), vec![frame(), b]);
        let text = std::fs::read_to_string(&path).unwrap();
        assert!(text.contains("1152904768.768371"), "{text}");
    }

    #[test]
    fn reader_names_line_and_column() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("frames.csv");
        write_frames(&path, &[frame()], Some("map")).unwrap();
        let text = std::fs::read_to_string(&path)
            .unwrap()
            .replace(",640,", ",wide,");
        std::fs::write(&path, text).unwrap();
        let err = read_frames(&path).unwrap_err().to_string();
        assert!(
            err.contains("frames.csv:2:") && err.contains("column `width`") && err.contains("wide"),
            "{err}"
        );
    }

    #[test]
    fn reader_rejects_missing_columns_bad_keys_and_duplicates() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("f.csv");
        std::fs::write(&path, "key,lab\nx,y\n").unwrap();
        assert!(
            read_frames(&path)
                .unwrap_err()
                .to_string()
                .contains("missing column `part`")
        );
        let mut bad = frame();
        bad.key = "Fr.A".into();
        write_frames(&path, &[bad], None).unwrap();
        assert!(
            read_frames(&path)
                .unwrap_err()
                .to_string()
                .contains("column `key`")
        );
        write_frames(&path, &[frame(), frame()], None).unwrap();
        assert!(
            read_frames(&path)
                .unwrap_err()
                .to_string()
                .contains("duplicate key, first on line 2")
        );
    }

    #[test]
    fn time_text_is_exact() {
        assert_eq!(parse_time("1152904768.768371"), Some(1_152_904_768_768_371));
        assert_eq!(parse_time("5.5"), Some(5_500_000));
        assert_eq!(format_time(5_500_000), "5.500000");
        assert_eq!(parse_time("1.1234567"), None);
        assert_eq!(parse_time("abc"), None);
    }
}
