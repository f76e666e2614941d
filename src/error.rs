//! The library's error type. Every failure has a kind a caller can act on ([`Kind`]: not found, invalid
//! input, damaged data, I/O, interrupted, unsupported), names what it concerns (the file and line, the
//! key, the URL) and carries the chain of what was being done. The binary prints the chain; the Python
//! binding raises the exception of the kind (docs/architecture.md, "Errors").

use std::fmt;
use std::path::{Path, PathBuf};

/// A library result.
pub type Result<T, E = Error> = std::result::Result<T, E>;

/// What kind of failure an [`Error`] is: what a caller can do about it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kind {
    /// A file, folder, key or URL that is not there: give the right one, or make it first.
    NotFound,
    /// A value, option or file content that is not valid: fix the input.
    Invalid,
    /// Data that fails its own checks (a checksum, a size, a frame that does not decode): write it
    /// again from its sources.
    Damaged,
    /// The operating system failed a read or write (permissions, a full disk).
    Io,
    /// A stop was asked for (a signal) before the work finished; rerunning goes on.
    Interrupted,
    /// Something this build or this format version does not do: another version or feature does.
    Unsupported,
}

/// What a [`Error::NotFound`] looked for.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Subject {
    /// A file or folder.
    File(PathBuf),
    /// A sample or image key, in the dataset or source named by the message.
    Key(String),
    /// An object store URL.
    Url(String),
}

impl fmt::Display for Subject {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Subject::File(path) => write!(f, "{}", path.display()),
            Subject::Key(key) => write!(f, "key `{key}`"),
            Subject::Url(url) => f.write_str(url),
        }
    }
}

/// Everything the library can fail with. Each variant carries what it concerns where there is one,
/// so that the binary can print one message that tells the user what to fix.
#[derive(Debug)]
pub enum Error {
    /// An I/O error on a file or directory (of kind [`Kind::NotFound`] when the file is not there).
    Io {
        /// The file or directory.
        path: PathBuf,
        /// The underlying error.
        source: std::io::Error,
    },
    /// An image could not be decoded or encoded (damaged data).
    Image {
        /// The image file.
        path: PathBuf,
        /// What the codec said.
        message: String,
    },
    /// A file's content does not match its format (invalid input).
    Format {
        /// The file.
        path: PathBuf,
        /// The 1-based line (or CSV row) where known.
        line: Option<u64>,
        /// What is wrong and what to do about it.
        message: String,
    },
    /// A parameter or option is invalid (not tied to one file).
    Invalid(String),
    /// A file, key or URL that is not there.
    NotFound {
        /// What was looked for.
        subject: Subject,
        /// The whole message: what was looked for (naming it), where, and what to do.
        message: String,
    },
    /// Data that fails its own checks.
    Damaged {
        /// The damaged file (a shard, an index, a weight file).
        path: PathBuf,
        /// Which check failed and what to do.
        message: String,
    },
    /// Something this build or format version does not do.
    Unsupported {
        /// The file, where one is concerned (e.g. one written by an older coldforge).
        path: Option<PathBuf>,
        /// What is not supported and what to do.
        message: String,
    },
    /// A stop was asked for before the work finished.
    Interrupted(String),
    /// An error with what to do about it, said after it (`error\n(hint)`).
    Hint {
        /// The error.
        error: Box<Error>,
        /// What to do.
        hint: String,
    },
    /// An error with what was being done when it happened.
    Context {
        /// What was being done.
        context: String,
        /// The error.
        error: Box<Error>,
    },
}

/// Why some bytes, a field or a setting are wrong, from a check that does not know where they came
/// from (a frame's decoder, a header's parser, an effect's bounds): its caller places it on the file,
/// row or key ([`Reason::damaged`], [`Reason::invalid`], or a message of its own) — so the check stays
/// reusable over bytes in memory, and no reason reaches a user without its place.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Reason(String);

impl Reason {
    /// The reason as text.
    pub fn as_str(&self) -> &str {
        &self.0
    }

    /// The reason as damaged data in `path`.
    pub fn damaged(self, path: impl AsRef<Path>) -> Error {
        Error::damaged(path, self.0)
    }

    /// The reason as invalid input, after `place` (the file and row, the field or the setting).
    pub fn invalid(self, place: impl fmt::Display) -> Error {
        Error::invalid(format!("{place}: {}", self.0))
    }
}

impl fmt::Display for Reason {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::ops::Deref for Reason {
    type Target = str;
    fn deref(&self) -> &str {
        &self.0
    }
}

impl From<String> for Reason {
    fn from(reason: String) -> Self {
        Reason(reason)
    }
}

impl From<&str> for Reason {
    fn from(reason: &str) -> Self {
        Reason(reason.to_string())
    }
}

impl From<Reason> for String {
    fn from(reason: Reason) -> Self {
        reason.0
    }
}

/// A panic's message, from its payload (`panic!` with a literal gives a `&str`, with arguments a
/// `String`); None for another payload.
pub fn panic_message(payload: &(dyn std::any::Any + Send)) -> Option<&str> {
    payload
        .downcast_ref::<String>()
        .map(String::as_str)
        .or_else(|| payload.downcast_ref::<&str>().copied())
}

impl Error {
    /// An I/O error on `path`.
    pub fn io(path: impl AsRef<Path>, source: std::io::Error) -> Self {
        Error::Io {
            path: path.as_ref().to_path_buf(),
            source,
        }
    }

    /// A format error in `path`, at `line` where known.
    pub fn format(path: impl AsRef<Path>, line: Option<u64>, message: impl Into<String>) -> Self {
        Error::Format {
            path: path.as_ref().to_path_buf(),
            line,
            message: message.into(),
        }
    }

    /// An image codec error on `path`.
    pub fn image(path: impl AsRef<Path>, message: impl fmt::Display) -> Self {
        Error::Image {
            path: path.as_ref().to_path_buf(),
            message: message.to_string(),
        }
    }

    /// An invalid parameter.
    pub fn invalid(message: impl Into<String>) -> Self {
        Error::Invalid(message.into())
    }

    /// A file or folder that is not there (`message`, whole: naming it, what it should have been, what
    /// to do).
    pub fn file_not_found(path: impl AsRef<Path>, message: impl Into<String>) -> Self {
        Error::NotFound {
            subject: Subject::File(path.as_ref().to_path_buf()),
            message: message.into(),
        }
    }

    /// A key that is not there (`message`, whole: naming it and where it was looked for).
    pub fn key_not_found(key: impl Into<String>, message: impl Into<String>) -> Self {
        Error::NotFound {
            subject: Subject::Key(key.into()),
            message: message.into(),
        }
    }

    /// Data in `path` that fails its own checks.
    pub fn damaged(path: impl AsRef<Path>, message: impl Into<String>) -> Self {
        Error::Damaged {
            path: path.as_ref().to_path_buf(),
            message: message.into(),
        }
    }

    /// Something this build or format version does not do, concerning `path` where there is one.
    pub fn unsupported(path: Option<&Path>, message: impl Into<String>) -> Self {
        Error::Unsupported {
            path: path.map(Path::to_path_buf),
            message: message.into(),
        }
    }

    /// Work stopped on request before it finished.
    pub fn interrupted(message: impl Into<String>) -> Self {
        Error::Interrupted(message.into())
    }

    /// The kind: what a caller can do about it (a context keeps its cause's).
    pub fn kind(&self) -> Kind {
        match self {
            Error::Io { source, .. } => match source.kind() {
                std::io::ErrorKind::NotFound => Kind::NotFound,
                std::io::ErrorKind::Interrupted => Kind::Interrupted,
                _ => Kind::Io,
            },
            Error::Image { .. } | Error::Damaged { .. } => Kind::Damaged,
            Error::Format { .. } | Error::Invalid(_) => Kind::Invalid,
            Error::NotFound { .. } => Kind::NotFound,
            Error::Unsupported { .. } => Kind::Unsupported,
            Error::Interrupted(_) => Kind::Interrupted,
            Error::Context { error, .. } | Error::Hint { error, .. } => error.kind(),
        }
    }

    /// The error under every context: the one whose kind and subject these are.
    pub fn cause(&self) -> &Error {
        match self {
            Error::Context { error, .. } | Error::Hint { error, .. } => error.cause(),
            e => e,
        }
    }

    /// What a not-found error looked for; None for another kind (an I/O error's missing file included:
    /// its path is [`Error::path`]).
    pub fn subject(&self) -> Option<&Subject> {
        match self.cause() {
            Error::NotFound { subject, .. } => Some(subject),
            _ => None,
        }
    }

    /// The file the error concerns, where there is one.
    pub fn path(&self) -> Option<&Path> {
        match self.cause() {
            Error::Io { path, .. }
            | Error::Image { path, .. }
            | Error::Format { path, .. }
            | Error::Damaged { path, .. }
            | Error::NotFound {
                subject: Subject::File(path),
                ..
            } => Some(path),
            Error::Unsupported { path, .. } => path.as_deref(),
            _ => None,
        }
    }

    /// This error, prefixed with what was being done (`context: error`).
    #[must_use]
    pub fn context(self, context: impl Into<String>) -> Self {
        Error::Context {
            context: context.into(),
            error: Box::new(self),
        }
    }

    /// This error followed by what to do about it (`error\n(hint)`), keeping its kind.
    #[must_use]
    pub fn hint(self, hint: impl Into<String>) -> Self {
        Error::Hint {
            error: Box::new(self),
            hint: hint.into(),
        }
    }

    /// The I/O error underneath, if any (e.g. to tell a closed pipe from a real failure).
    pub fn io_error(&self) -> Option<&std::io::Error> {
        match self {
            Error::Io { source, .. } => Some(source),
            Error::Context { error, .. } | Error::Hint { error, .. } => error.io_error(),
            _ => None,
        }
    }
}

/// Marks the start of a setting's name in a message ([`setting`]).
const SETTING_START: char = '⟨';
/// Marks its end.
const SETTING_END: char = '⟩';

/// A setting named in a message (`setting("kb")`, `setting("max_memory")`), by its name in the
/// library's options: each front end writes it in its own terms — the binary as its flag (`--kb`,
/// `--max-memory`), the Python binding as its argument (`kb=`), [`Error`]'s `Display` as `` `kb` ``.
/// Library messages never spell a command-line flag themselves.
pub fn setting(name: &str) -> String {
    format!("{SETTING_START}{name}{SETTING_END}")
}

/// `text` with each setting it names ([`setting`]) written by `phrase`.
pub fn phrase_settings(text: &str, phrase: &dyn Fn(&str) -> String) -> String {
    let mut out = String::with_capacity(text.len());
    let mut rest = text;
    while let Some(start) = rest.find(SETTING_START) {
        out.push_str(&rest[..start]);
        let after = &rest[start + SETTING_START.len_utf8()..];
        match after.find(SETTING_END) {
            Some(end) => {
                out.push_str(&phrase(&after[..end]));
                rest = &after[end + SETTING_END.len_utf8()..];
            }
            None => {
                rest = after;
            }
        }
    }
    out.push_str(rest);
    out
}

/// A setting as [`Error`]'s `Display` writes it: `` `name` ``.
pub fn plain_setting(name: &str) -> String {
    format!("`{name}`")
}

impl Error {
    /// The message with every setting it names written by `phrase` (the binary: `--kb`; Python: `kb=`).
    pub fn render(&self, phrase: &dyn Fn(&str) -> String) -> String {
        phrase_settings(&Raw(self).to_string(), phrase)
    }
}

impl fmt::Display for Error {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.render(&plain_setting))
    }
}

/// An error's message with its settings still marked.
struct Raw<'a>(&'a Error);

impl fmt::Display for Raw<'_> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self.0 {
            Error::Io { path, source } => write!(f, "{}: {}", path.display(), source),
            Error::Image { path, message } => {
                write!(f, "{}: image error: {}", path.display(), message)
            }
            Error::Format {
                path,
                line: Some(line),
                message,
            } => write!(f, "{}:{}: {}", path.display(), line, message),
            Error::Format {
                path,
                line: None,
                message,
            } => write!(f, "{}: {}", path.display(), message),
            Error::Invalid(message) | Error::Interrupted(message) => f.write_str(message),
            Error::NotFound { message, .. } => f.write_str(message),
            Error::Damaged { path, message }
            | Error::Unsupported {
                path: Some(path),
                message,
            } => write!(f, "{}: {}", path.display(), message),
            Error::Unsupported {
                path: None,
                message,
            } => f.write_str(message),
            Error::Context { context, error } => write!(f, "{context}: {}", Raw(error)),
            Error::Hint { error, hint } => write!(f, "{}\n({hint})", Raw(error)),
        }
    }
}

/// Every message is whole (an I/O error's shows its cause), so no error gives a `source`: an error chain
/// printed cause by cause says each thing once.
impl std::error::Error for Error {}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn format_error_names_file_and_line() {
        let e = Error::format("a/places.lst", Some(7), "expected two fields");
        assert_eq!(e.to_string(), "a/places.lst:7: expected two fields");
    }

    #[test]
    fn an_io_error_says_its_cause_once() {
        let e = Error::io("x.jpeg", std::io::Error::other("disk on fire")).context("reading");
        let chain = format!("{:#}", anyhow::Error::from(e));
        assert_eq!(chain, "reading: x.jpeg: disk on fire");
    }

    #[test]
    fn a_kind_survives_its_context_and_names_its_subject() {
        let e = Error::file_not_found("run/model.bpk", "run/model.bpk: no trained weights yet")
            .context("evaluating");
        assert_eq!(e.kind(), Kind::NotFound);
        assert_eq!(e.path(), Some(Path::new("run/model.bpk")));
        assert_eq!(
            e.to_string(),
            "evaluating: run/model.bpk: no trained weights yet"
        );
        let missing = Error::io("a.csv", std::io::Error::from(std::io::ErrorKind::NotFound));
        assert_eq!(missing.kind(), Kind::NotFound);
        let denied = Error::io(
            "a.csv",
            std::io::Error::from(std::io::ErrorKind::PermissionDenied),
        );
        assert_eq!(denied.kind(), Kind::Io);
        let key = Error::key_not_found("s-0001", "shards/: no sample with key `s-0001`");
        assert_eq!(key.subject(), Some(&Subject::Key("s-0001".into())));
        assert_eq!(key.to_string(), "shards/: no sample with key `s-0001`");
        assert_eq!(
            Error::damaged("a.tar", "SHA-256 differs").kind(),
            Kind::Damaged
        );
        assert_eq!(Error::image("a.png", "bad").kind(), Kind::Damaged);
        assert_eq!(Error::format("a.csv", Some(2), "bad").kind(), Kind::Invalid);
        let old = Error::unsupported(Some(Path::new("i.json")), "older");
        assert_eq!(
            (old.kind(), old.to_string().as_str()),
            (Kind::Unsupported, "i.json: older")
        );
        assert_eq!(Error::interrupted("stopped").kind(), Kind::Interrupted);
    }

    #[test]
    fn a_setting_is_written_in_each_front_ends_terms() {
        let e = Error::invalid(format!("K_b is too small: give a larger {}", setting("kb")))
            .context(format!("with {}", setting("max_memory")));
        assert_eq!(
            e.to_string(),
            "with `max_memory`: K_b is too small: give a larger `kb`"
        );
        let flag = |s: &str| format!("--{}", s.replace('_', "-"));
        assert_eq!(
            e.render(&flag),
            "with --max-memory: K_b is too small: give a larger --kb"
        );
        assert_eq!(phrase_settings("no setting", &flag), "no setting");
    }

    #[test]
    fn io_error_names_path() {
        let e = Error::io("x.jpeg", std::io::Error::from(std::io::ErrorKind::NotFound));
        assert!(e.to_string().starts_with("x.jpeg: "));
    }
}
