//! The key table `index.keys`: where every sample of a shard folder lies, found by key without reading
//! anything else of the index. `get`, the trainer and the Python `Shards` read it; its cost does not grow
//! with the folder (a binary search of 24-byte records by positioned reads: about 27 reads at 100 M
//! samples, one page each).
//!
//! Layout (little-endian): the magic `CFKEYS01`; the record count (u64); the shard count (u32); the
//! container (u8: 0 `tar.zst`, 1 `tar`) and codec (u8: 0 jpg, 1 png, 2 npy); the folder's format tag
//! and the shard name prefix (each a u16 length, then its bytes), zero-padded to a multiple of 8; then the records, sorted, each: the
//! key's hash (u64: the first 8 bytes of its SHA-256, big-endian), the shard number (u32), the frame's
//! length (u32) and byte offset (u64). Two keys may share a hash: a lookup tries each record with the
//! key's hash and keeps the one whose tar member is named for the key, so the shard itself confirms it.

use crate::shard::{self, Codec, Container};
use crate::{Error, Result};
use std::io::Write as _;
use std::os::unix::fs::FileExt as _;
use std::path::{Path, PathBuf};

/// The key table's file name in a shard folder.
pub const KEYS_FILE: &str = "index.keys";

const MAGIC: &[u8; 8] = b"CFKEYS01";
/// Bytes per record.
pub const RECORD_BYTES: usize = 24;

/// One sample's place in the table.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub struct Record {
    /// [`key_hash`] of its key.
    pub hash: u64,
    /// Its shard's number.
    pub shard: u32,
    /// Its frame's byte offset in the shard.
    pub offset: u64,
    /// Its frame's length.
    pub length: u32,
}

impl Record {
    fn to_bytes(self) -> [u8; RECORD_BYTES] {
        let mut b = [0u8; RECORD_BYTES];
        b[0..8].copy_from_slice(&self.hash.to_le_bytes());
        b[8..12].copy_from_slice(&self.shard.to_le_bytes());
        b[12..16].copy_from_slice(&self.length.to_le_bytes());
        b[16..24].copy_from_slice(&self.offset.to_le_bytes());
        b
    }

    fn from_bytes(b: &[u8; RECORD_BYTES]) -> Record {
        let u32_at = |i: usize| u32::from_le_bytes(b[i..i + 4].try_into().expect("4 bytes"));
        let u64_at = |i: usize| u64::from_le_bytes(b[i..i + 8].try_into().expect("8 bytes"));
        Record {
            hash: u64_at(0),
            shard: u32_at(8),
            length: u32_at(12),
            offset: u64_at(16),
        }
    }
}

/// The hash a key is filed under: the first 8 bytes of its SHA-256, big-endian (the same on every
/// machine and build).
pub fn key_hash(key: &str) -> u64 {
    use sha2::Digest;
    let d = sha2::Sha256::digest(key.as_bytes());
    u64::from_be_bytes(d[..8].try_into().expect("8 bytes"))
}

/// What the table's header records about its folder: enough to find and read a sample.
#[derive(Debug, Clone, PartialEq)]
pub struct Header {
    /// Records (samples) in the table.
    pub records: u64,
    /// Shards in the folder.
    pub shards: u32,
    /// How the shards hold their samples.
    pub container: Container,
    /// The image codec.
    pub codec: Codec,
    /// The folder's format tag, as `index.json` records it (`coldforge-shards/2`).
    pub format: String,
    /// The shard name prefix.
    pub name: String,
}

fn container_code(c: Container) -> u8 {
    match c {
        Container::TarZst => 0,
        Container::Tar => 1,
    }
}

fn codec_code(c: Codec) -> u8 {
    match c {
        Codec::Jpg => 0,
        Codec::Png => 1,
        Codec::Npy => 2,
    }
}

impl Header {
    fn to_bytes(&self) -> Vec<u8> {
        let mut b = Vec::with_capacity(64);
        b.extend(MAGIC);
        b.extend(self.records.to_le_bytes());
        b.extend(self.shards.to_le_bytes());
        b.push(container_code(self.container));
        b.push(codec_code(self.codec));
        for text in [&self.format, &self.name] {
            b.extend(
                u16::try_from(text.len())
                    .expect("format tags and shard name prefixes are short")
                    .to_le_bytes(),
            );
            b.extend(text.as_bytes());
        }
        b.resize(b.len().div_ceil(8) * 8, 0);
        b
    }

    /// Parses a header from the start of a table (`bytes` holds at least its first 64 KiB, or all of
    /// it); returns it and where the records start.
    fn parse(bytes: &[u8]) -> std::result::Result<(Header, u64), crate::error::Reason> {
        if bytes.len() < 24 || &bytes[..8] != MAGIC {
            return Err("not a coldforge key table (no CFKEYS01 at its start)".into());
        }
        let records = u64::from_le_bytes(bytes[8..16].try_into().expect("8 bytes"));
        let shards = u32::from_le_bytes(bytes[16..20].try_into().expect("4 bytes"));
        let container = match bytes[20] {
            0 => Container::TarZst,
            1 => Container::Tar,
            c => return Err(format!("unknown container code {c}").into()),
        };
        let codec = match bytes[21] {
            0 => Codec::Jpg,
            1 => Codec::Png,
            2 => Codec::Npy,
            c => return Err(format!("unknown codec code {c}").into()),
        };
        // A u16 length, then that many bytes of UTF-8; returns the text and where the next field starts.
        let text_at = |at: usize| -> Option<(String, usize)> {
            let len = usize::from(u16::from_le_bytes(bytes.get(at..at + 2)?.try_into().ok()?));
            let text = std::str::from_utf8(bytes.get(at + 2..at + 2 + len)?).ok()?;
            Some((text.to_string(), at + 2 + len))
        };
        let (format, at) = text_at(22).ok_or("the format tag is cut short or not text")?;
        let (name, end) = text_at(at)
            .filter(|(n, _)| crate::manifest::is_valid_key(n))
            .ok_or("the shard name prefix is cut short or not a key")?;
        let start = end.div_ceil(8) * 8;
        Ok((
            Header {
                records,
                shards,
                container,
                codec,
                format,
                name,
            },
            start as u64,
        ))
    }

    /// The file name of shard `s`.
    pub fn shard_name(&self, s: u32) -> String {
        format!("{}-{s:06}.{}", self.name, self.container.ext())
    }
}

/// Writes the table of `records` (sorted here) under `header` into `dir`, atomically.
///
/// # Errors
/// A write failure, naming the file.
pub fn write(dir: &Path, header: &Header, mut records: Vec<Record>) -> Result<()> {
    records.sort_unstable();
    write_sorted(dir, header, records)
}

/// Records the merge's [`Sorter`] sorts in memory at once (8 Mi records, 192 MiB): a larger table is sorted
/// in runs of this many, each spilled to a temporary beside the table, then merged.
pub const SORT_CHUNK: usize = 8 << 20;

/// The table's records in any order, written atomically by [`Sorter::finish`] while holding at most
/// `chunk` in memory: up to `chunk` are sorted in memory (as [`write`]); more are sorted in runs of
/// `chunk`, each written to a temporary in the folder ([`crate::files::AtomicFile`], never committed:
/// removed when done, and by the next run after a kill), and merged into the table. The bytes are the
/// same either way.
#[derive(Debug)]
pub struct Sorter {
    dir: PathBuf,
    chunk: usize,
    held: Vec<Record>,
    runs: Vec<crate::files::AtomicFile>,
    count: u64,
}

impl Sorter {
    /// A sorter for a table in `dir` holding at most `chunk` records in memory.
    pub fn new(dir: &Path, chunk: usize) -> Sorter {
        Sorter {
            dir: dir.to_path_buf(),
            chunk: chunk.max(1),
            held: Vec::new(),
            runs: Vec::new(),
            count: 0,
        }
    }

    /// Records pushed so far.
    pub fn len(&self) -> u64 {
        self.count
    }

    /// Whether none has been pushed.
    pub fn is_empty(&self) -> bool {
        self.count == 0
    }

    /// Adds a record, spilling a sorted run when `chunk` are held.
    ///
    /// # Errors
    /// A run that cannot be written, naming its file.
    pub fn push(&mut self, r: Record) -> Result<()> {
        self.held.push(r);
        self.count += 1;
        if self.held.len() == self.chunk {
            let run = spill(&self.dir, &mut self.held, self.runs.len())?;
            self.runs.push(run);
        }
        Ok(())
    }

    /// Writes the table under `header`, merging the runs; they are removed.
    ///
    /// # Errors
    /// A write or read failure, naming the file; other than `header.records` records.
    pub fn finish(mut self, header: &Header) -> Result<()> {
        if self.runs.is_empty() {
            return write(&self.dir, header, self.held);
        }
        if !self.held.is_empty() {
            let run = spill(&self.dir, &mut self.held, self.runs.len())?;
            self.runs.push(run);
        }
        self.held = Vec::new();
        let mut readers = self
            .runs
            .iter()
            .map(|run| {
                let path = run.temp_path();
                std::fs::File::open(path)
                    .map(|f| (std::io::BufReader::with_capacity(1 << 16, f), path))
                    .map_err(|e| Error::io(path, e))
            })
            .collect::<Result<Vec<_>>>()?;
        let failed = std::cell::RefCell::new(None);
        let mut next = |i: usize| -> Option<Record> {
            use std::io::Read as _;
            let (reader, path) = &mut readers[i];
            let mut b = [0u8; RECORD_BYTES];
            match reader.read_exact(&mut b) {
                Ok(()) => Some(Record::from_bytes(&b)),
                Err(e) if e.kind() == std::io::ErrorKind::UnexpectedEof => None,
                Err(e) => {
                    failed.borrow_mut().get_or_insert(Error::io(path, e));
                    None
                }
            }
        };
        // The smallest head of every run, run number breaking ties (equal records are equal bytes).
        let mut heads = std::collections::BinaryHeap::new();
        for i in 0..self.runs.len() {
            if let Some(r) = next(i) {
                heads.push(std::cmp::Reverse((r, i)));
            }
        }
        let merged = std::iter::from_fn(|| {
            let std::cmp::Reverse((r, i)) = heads.pop()?;
            if let Some(n) = next(i) {
                heads.push(std::cmp::Reverse((n, i)));
            }
            Some(r)
        });
        let written = write_sorted(&self.dir, header, merged);
        match failed.into_inner() {
            Some(e) => Err(e),
            None => written,
        }
    }
}

/// Sorts `held` and writes it to a new temporary run in `dir`, emptying it.
fn spill(dir: &Path, held: &mut Vec<Record>, n: usize) -> Result<crate::files::AtomicFile> {
    held.sort_unstable();
    let run = crate::files::AtomicFile::create(&dir.join(format!("{KEYS_FILE}.run{n}")))?;
    let mut w = std::io::BufWriter::with_capacity(1 << 20, run.file());
    let fail = |e: std::io::Error| Error::io(run.temp_path(), e);
    for r in held.drain(..) {
        w.write_all(&r.to_bytes()).map_err(fail)?;
    }
    w.flush().map_err(fail)?;
    drop(w);
    Ok(run)
}

/// Writes the table of `records`, already in table order, under `header` into `dir`, atomically,
/// streaming them (a table larger than memory can be written).
///
/// # Errors
/// Records out of order, or other than `header.records` of them (nothing is left in place); a write
/// failure, naming the file.
pub fn write_sorted(
    dir: &Path,
    header: &Header,
    records: impl IntoIterator<Item = Record>,
) -> Result<()> {
    let path = dir.join(KEYS_FILE);
    let file = crate::files::AtomicFile::create(&path)?;
    {
        let mut w = std::io::BufWriter::with_capacity(1 << 20, file.file());
        let fail = |e: std::io::Error| Error::io(file.temp_path(), e);
        w.write_all(&header.to_bytes()).map_err(fail)?;
        let mut last: Option<Record> = None;
        let mut n = 0u64;
        for r in records {
            if last.is_some_and(|l| l > r) {
                return Err(Error::invalid(format!(
                    "{}: key table records out of order (record {n})",
                    path.display()
                )));
            }
            w.write_all(&r.to_bytes()).map_err(fail)?;
            last = Some(r);
            n += 1;
        }
        if n != header.records {
            return Err(Error::invalid(format!(
                "{}: {n} records, but the header says {}",
                path.display(),
                header.records
            )));
        }
        w.flush().map_err(fail)?;
    }
    file.commit()
}

/// An open key table.
#[derive(Debug)]
pub struct KeyTable {
    dir: PathBuf,
    path: PathBuf,
    file: std::fs::File,
    header: Header,
    start: u64,
    /// The folder's materialize.json, read the first time a key is not found (None: unreadable).
    config: std::sync::OnceLock<Option<super::Config>>,
}

impl KeyTable {
    /// Opens the key table of the shard folder `dir` (its header only).
    ///
    /// # Errors
    /// No table (a folder not yet merged, or written by a coldforge before the table existed: the error
    /// says how to write it), or one that is damaged or cut short.
    pub fn open(dir: &Path) -> Result<KeyTable> {
        let path = dir.join(KEYS_FILE);
        let file = match std::fs::File::open(&path) {
            Ok(f) => f,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
                let hint = if dir.join("index.json").exists() {
                    format!(
                        "the folder was indexed by an older coldforge; write the table with `coldforge materialize --merge --out {}`",
                        dir.display()
                    )
                } else {
                    "the folder is not a finished shard folder (`coldforge materialize` writes index.json and index.keys last)".into()
                };
                return Err(Error::file_not_found(
                    &path,
                    format!("{} is missing: {hint}", path.display()),
                ));
            }
            Err(e) => return Err(Error::io(&path, e)),
        };
        let size = file.metadata().map_err(|e| Error::io(&path, e))?.len();
        let mut head = vec![0u8; size.min(1 << 16) as usize];
        file.read_exact_at(&mut head, 0)
            .map_err(|e| Error::io(&path, e))?;
        let damaged = |m: crate::error::Reason| {
            Error::damaged(
                &path,
                format!(
                    "{m}; rebuild it with `coldforge materialize --merge --out {}`",
                    dir.display()
                ),
            )
        };
        let (header, start) = Header::parse(&head).map_err(damaged)?;
        // A folder of another format version is refused by name, as its index.json would be.
        crate::formats::check_readable(
            &path,
            &header.format,
            super::FORMAT,
            crate::formats::SHARDS_OLDER,
        )?;
        let want = header
            .records
            .checked_mul(RECORD_BYTES as u64)
            .and_then(|r| r.checked_add(start));
        if want != Some(size) {
            return Err(damaged(
                format!(
                    "{size} bytes, but its header promises {} records",
                    header.records
                )
                .into(),
            ));
        }
        Ok(KeyTable {
            dir: dir.to_path_buf(),
            path,
            file,
            header,
            start,
            config: std::sync::OnceLock::new(),
        })
    }

    /// The header.
    pub fn header(&self) -> &Header {
        &self.header
    }

    /// Samples in the folder.
    pub fn len(&self) -> u64 {
        self.header.records
    }

    /// Whether the folder has no samples.
    pub fn is_empty(&self) -> bool {
        self.header.records == 0
    }

    /// Record `i`.
    fn record(&self, i: u64) -> Result<Record> {
        let mut b = [0u8; RECORD_BYTES];
        self.file
            .read_exact_at(&mut b, self.start + i * RECORD_BYTES as u64)
            .map_err(|e| Error::io(&self.path, e))?;
        Ok(Record::from_bytes(&b))
    }

    /// The records filed under `key`'s hash (one, almost always; none for a key the folder lacks).
    ///
    /// # Errors
    /// A read failure.
    pub fn candidates(&self, key: &str) -> Result<Vec<Record>> {
        let hash = key_hash(key);
        // The first record whose hash is not below the key's.
        let (mut lo, mut hi) = (0u64, self.header.records);
        while lo < hi {
            let mid = lo + (hi - lo) / 2;
            if self.record(mid)?.hash < hash {
                lo = mid + 1;
            } else {
                hi = mid;
            }
        }
        let mut found = Vec::new();
        while lo < self.header.records {
            let r = self.record(lo)?;
            if r.hash != hash {
                break;
            }
            found.push(r);
            lo += 1;
        }
        Ok(found)
    }

    /// The path of the shard a record names.
    pub fn shard_path(&self, r: &Record) -> PathBuf {
        self.dir.join(self.header.shard_name(r.shard))
    }

    /// Reads sample `key`: its stored image bytes and its metadata, confirmed by its tar member's name.
    ///
    /// # Errors
    /// A key the folder lacks; a missing, truncated or damaged shard, or a table that does not match it
    /// (naming the shard and key).
    pub fn read(&self, key: &str) -> Result<(Vec<u8>, Vec<u8>)> {
        self.read_if_held(key)?.ok_or_else(|| {
            Error::key_not_found(
                key,
                format!(
                    "{}: no sample with key `{key}` ({} samples)",
                    self.dir.display(),
                    self.header.records
                ),
            )
        })
    }

    /// Whether the folder's dataset (materialize.json) holds `key`; None when it cannot be read.
    pub fn dataset_holds(&self, key: &str) -> Option<bool> {
        self.config
            .get_or_init(|| super::read_config(&self.dir).ok())
            .as_ref()
            .map(|c| c.holds(key))
    }

    /// Sample `key` as [`KeyTable::read`] gives it, or None when the folder's dataset does not hold it.
    ///
    /// # Errors
    /// A key the dataset holds but the table has no record of (the table is damaged), and the errors of
    /// [`KeyTable::read`] but the missing key.
    pub fn read_if_held(&self, key: &str) -> Result<Option<(Vec<u8>, Vec<u8>)>> {
        let candidates = self.candidates(key)?;
        if candidates.is_empty() {
            if self.dataset_holds(key) == Some(true) {
                return Err(Error::damaged(
                    &self.path,
                    format!(
                        "has no record of `{key}`, which the dataset holds (materialize.json): the table is damaged; rebuild it with `coldforge materialize --merge --out {}`",
                        self.dir.display()
                    ),
                ));
            }
            return Ok(None);
        }
        let want = format!("{key}.{}", self.header.codec.ext());
        let mut last = None;
        for r in &candidates {
            if r.shard >= self.header.shards {
                last = Some((
                    self.path.clone(),
                    format!(
                        "the key table puts it in shard #{}, but there are {} shards",
                        r.shard, self.header.shards
                    ),
                ));
                continue;
            }
            let path = self.shard_path(r);
            match shard::read_sample(&path, self.header.container, r.offset, u64::from(r.length)) {
                Ok(sample) if sample.image_name == want => {
                    return Ok(Some((sample.image, sample.json)));
                }
                Ok(sample) => {
                    last = Some((
                        path,
                        format!(
                            "the index points at member {}, not {want}: index and shard do not match",
                            sample.image_name
                        ),
                    ));
                }
                Err(m) => last = Some((path, m.into())),
            }
        }
        let (path, m) = last.expect("at least one candidate");
        if self.dataset_holds(key) == Some(false) {
            // A record under the key's hash that is another key's (a hash shared): not this dataset's.
            return Ok(None);
        }
        Err(Error::image(
            &path,
            format!(
                "sample {key}: {m} (`coldforge verify {}` lists every damaged sample)",
                self.dir.display()
            ),
        ))
    }

    /// Checks a file name that `get` would write one of this folder's images to, with its metadata
    /// beside it as the same name with `.json`: a `.json` name would be overwritten by that metadata, and
    /// an image extension other than the folder's codec would name, say, JPEG bytes `.png`. Other
    /// extensions, or none, are the caller's choice.
    ///
    /// # Errors
    /// Either of those, saying which extension to use.
    pub fn check_out_path(&self, out: &Path) -> Result<()> {
        let codec = self.header.codec.ext();
        let ext = out
            .extension()
            .map(|e| e.to_string_lossy().to_ascii_lowercase());
        let wrong = match ext.as_deref() {
            Some("json") => {
                Some("its metadata goes to the same name with .json, which would overwrite it")
            }
            Some("jpeg") if codec == "jpg" => None,
            Some(e @ ("jpg" | "jpeg" | "png" | "npy")) if e != codec => {
                Some("that extension names another format than the folder's samples")
            }
            _ => None,
        };
        match wrong {
            Some(why) => Err(Error::invalid(format!(
                "⟨out⟩ {}: {why}; this folder's samples are .{codec} files: name it .{codec}",
                out.display()
            ))),
            None => Ok(()),
        }
    }

    /// Whether the folder holds `key` (its record found and its member named for it).
    ///
    /// # Errors
    /// A key the dataset holds that cannot be read (a damaged table or shard): never taken for "absent".
    pub fn contains(&self, key: &str) -> Result<bool> {
        self.read_if_held(key).map(|found| found.is_some())
    }

    /// Every record, in table order, streamed in blocks (for `verify`).
    ///
    /// # Errors
    /// A read failure.
    pub fn for_each(&self, mut f: impl FnMut(Record)) -> Result<()> {
        const BLOCK: u64 = 1 << 14;
        let mut buf = vec![0u8; BLOCK as usize * RECORD_BYTES];
        let mut i = 0;
        while i < self.header.records {
            let n = BLOCK.min(self.header.records - i);
            let bytes = &mut buf[..n as usize * RECORD_BYTES];
            self.file
                .read_exact_at(bytes, self.start + i * RECORD_BYTES as u64)
                .map_err(|e| Error::io(&self.path, e))?;
            for chunk in bytes.chunks_exact(RECORD_BYTES) {
                f(Record::from_bytes(chunk.try_into().expect("a record")));
            }
            i += n;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn header(records: u64) -> Header {
        Header {
            records,
            shards: 3,
            container: Container::Tar,
            codec: Codec::Png,
            format: super::super::FORMAT.into(),
            name: "train-a".into(),
        }
    }

    #[test]
    fn records_and_header_round_trip() {
        let r = Record {
            hash: 0x0102_0304_0506_0708,
            shard: 7,
            offset: 1 << 40,
            length: 99,
        };
        assert_eq!(Record::from_bytes(&r.to_bytes()), r);
        let h = header(5);
        let bytes = h.to_bytes();
        assert_eq!(bytes.len() % 8, 0);
        assert_eq!(Header::parse(&bytes).unwrap(), (h, bytes.len() as u64));
        assert!(Header::parse(b"CFKEYS02xxxxxxxxxxxxxxxxxxxxxxxx").is_err());
    }

    #[test]
    fn get_refuses_a_file_name_its_metadata_would_overwrite_or_another_formats_extension() {
        let dir = tempfile::tempdir().unwrap();
        // header() is a PNG folder.
        write(dir.path(), &header(0), Vec::new()).unwrap();
        let table = KeyTable::open(dir.path()).unwrap();
        for ok in ["a.png", "a.PNG", "a", "a.bin", "sub.dir/a"] {
            table.check_out_path(Path::new(ok)).unwrap();
        }
        for bad in ["a.json", "a.jpg", "a.JPEG", "a.npy"] {
            let e = table
                .check_out_path(Path::new(bad))
                .unwrap_err()
                .to_string();
            assert!(e.contains(bad) && e.contains("name it .png"), "{e}");
        }
        let jpg = tempfile::tempdir().unwrap();
        let h = Header {
            codec: Codec::Jpg,
            ..header(0)
        };
        write(jpg.path(), &h, Vec::new()).unwrap();
        let table = KeyTable::open(jpg.path()).unwrap();
        table.check_out_path(Path::new("a.jpeg")).unwrap();
        assert!(table.check_out_path(Path::new("a.png")).is_err());
    }

    #[test]
    fn the_hash_is_sha256s_first_eight_bytes() {
        // SHA-256("abc") = ba7816bf 8f01cfea ...
        assert_eq!(key_hash("abc"), 0xba78_16bf_8f01_cfea);
    }

    #[test]
    fn lookups_find_every_record_of_a_hash_and_only_those() {
        let dir = tempfile::tempdir().unwrap();
        let keys: Vec<String> = (0..1000).map(|i| format!("k{i}")).collect();
        let mut records: Vec<Record> = keys
            .iter()
            .enumerate()
            .map(|(i, k)| Record {
                hash: key_hash(k),
                shard: (i % 3) as u32,
                offset: i as u64 * 10,
                length: 10,
            })
            .collect();
        // A collision: a second record under k5's hash.
        records.push(Record {
            hash: key_hash("k5"),
            shard: 2,
            offset: 5,
            length: 1,
        });
        write(dir.path(), &header(records.len() as u64), records).unwrap();
        let table = KeyTable::open(dir.path()).unwrap();
        assert_eq!(table.len(), 1001);
        for (i, k) in keys.iter().enumerate() {
            let c = table.candidates(k).unwrap();
            assert!(c.iter().any(|r| r.offset == i as u64 * 10), "{k}");
            assert_eq!(c.len(), if k == "k5" { 2 } else { 1 }, "{k}");
        }
        assert!(table.candidates("absent").unwrap().is_empty());
        let mut streamed = Vec::new();
        table.for_each(|r| streamed.push(r)).unwrap();
        assert!(streamed.is_sorted());
        assert_eq!(streamed.len(), 1001);
        // A table cut short is refused, saying how to rebuild it.
        let path = dir.path().join(KEYS_FILE);
        let bytes = std::fs::read(&path).unwrap();
        std::fs::write(&path, &bytes[..bytes.len() - 1]).unwrap();
        let e = KeyTable::open(dir.path()).unwrap_err().to_string();
        assert!(e.contains("--merge"), "{e}");
    }

    /// `records` through a [`Sorter`] of `chunk`.
    fn sorted_in_runs(dir: &Path, h: &Header, records: &[Record], chunk: usize) -> Result<()> {
        let mut sorter = Sorter::new(dir, chunk);
        for &r in records {
            sorter.push(r)?;
        }
        sorter.finish(h)
    }

    #[test]
    fn sorting_in_spilled_runs_writes_the_bytes_of_sorting_in_memory() {
        // Duplicates included (equal hashes, even equal records), in no order.
        let records: Vec<Record> = (0..1000u64)
            .map(|i| Record {
                hash: key_hash(&format!("k{}", i % 700)),
                shard: (i % 5) as u32,
                offset: (i * 7919) % 1000,
                length: 1 + (i % 3) as u32,
            })
            .collect();
        let h = header(records.len() as u64);
        let memory = tempfile::tempdir().unwrap();
        write(memory.path(), &h, records.clone()).unwrap();
        let want = std::fs::read(memory.path().join(KEYS_FILE)).unwrap();
        for chunk in [1, 7, 999, 1000, 5000] {
            let dir = tempfile::tempdir().unwrap();
            sorted_in_runs(dir.path(), &h, &records, chunk).unwrap();
            assert_eq!(
                std::fs::read(dir.path().join(KEYS_FILE)).unwrap(),
                want,
                "chunk {chunk}"
            );
            let left: Vec<_> = std::fs::read_dir(dir.path())
                .unwrap()
                .map(|e| e.unwrap().file_name())
                .collect();
            assert_eq!(left, [KEYS_FILE], "chunk {chunk}: the runs are removed");
        }
        // A count other than the header's is refused, and leaves neither table nor run.
        let dir = tempfile::tempdir().unwrap();
        let e = sorted_in_runs(dir.path(), &header(999), &records, 100)
            .unwrap_err()
            .to_string();
        assert!(e.contains("1000 records, but the header says 999"), "{e}");
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 0);
    }
}
