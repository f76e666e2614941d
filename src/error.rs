//! The library's error type: every failure names the file (and line or field) it concerns.

use std::fmt;
use std::path::{Path, PathBuf};

/// A library result.
pub type Result<T, E = Error> = std::result::Result<T, E>;

/// Everything the library can fail with. Each variant carries the path it concerns where there is one,
/// so that the binary can print one message that tells the user what to fix.
#[derive(Debug)]
pub enum Error {
    /// An I/O error on a file or directory.
    Io {
        /// The file or directory.
        path: PathBuf,
        /// The underlying error.
        source: std::io::Error,
    },
    /// An image could not be decoded or encoded.
    Image {
        /// The image file.
        path: PathBuf,
        /// What the codec said.
        message: String,
    },
    /// A file's content does not match its format.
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
    /// An error with what was being done when it happened.
    Context {
        /// What was being done.
        context: String,
        /// The error.
        error: Box<Error>,
    },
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

    /// This error, prefixed with what was being done (`context: error`).
    #[must_use]
    pub fn context(self, context: impl Into<String>) -> Self {
        Error::Context {
            context: context.into(),
            error: Box::new(self),
        }
    }

    /// The I/O error underneath, if any (e.g. to tell a closed pipe from a real failure).
    pub fn io_error(&self) -> Option<&std::io::Error> {
        match self {
            Error::Io { source, .. } => Some(source),
            Error::Context { error, .. } => error.io_error(),
            _ => None,
        }
    }
}

impl fmt::Display for Error {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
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
            Error::Invalid(message) => f.write_str(message),
            Error::Context { context, error } => write!(f, "{context}: {error}"),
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
    fn io_error_names_path() {
        let e = Error::io("x.jpeg", std::io::Error::from(std::io::ErrorKind::NotFound));
        assert!(e.to_string().starts_with("x.jpeg: "));
    }
}
