//! Atomic output: write to a temporary name in the destination folder, then rename, so an
//! interrupted run leaves either the old file or the new one, never half of one.

use std::io::Write;
use std::path::{Path, PathBuf};

fn temporary_name(path: &Path) -> PathBuf {
    // built from the name's bytes: two names that differ only where they are not UTF-8
    // must not share a temporary
    let mut name = std::ffi::OsString::from(".");
    name.push(path.file_name().unwrap_or_default());
    name.push(format!(".{}.tmp", std::process::id()));
    path.with_file_name(name)
}

/// A file written atomically a piece at a time: buffered under a temporary name and
/// renamed by [`AtomicWriter::commit`]; dropped uncommitted, it leaves nothing.
pub struct AtomicWriter {
    path: std::path::PathBuf,
    tmp: std::path::PathBuf,
    w: Option<std::io::BufWriter<std::fs::File>>,
}

impl AtomicWriter {
    pub fn create(path: &Path) -> std::io::Result<AtomicWriter> {
        if let Some(dir) = path.parent() {
            if !dir.as_os_str().is_empty() {
                std::fs::create_dir_all(dir)?;
            }
        }
        let tmp = temporary_name(path);
        let file = std::fs::File::create(&tmp)?;
        Ok(AtomicWriter {
            path: path.to_path_buf(),
            tmp,
            w: Some(std::io::BufWriter::with_capacity(1 << 20, file)),
        })
    }

    /// The file's final name.
    pub fn path(&self) -> &Path {
        &self.path
    }

    pub fn writer(&mut self) -> &mut std::io::BufWriter<std::fs::File> {
        self.w
            .as_mut()
            .expect("an AtomicWriter is written until it is committed")
    }

    /// Flushes, syncs and moves the file to its name; on failure nothing is left.
    pub fn commit(mut self) -> std::io::Result<()> {
        let w = self.w.take().expect("committed once");
        let result = (|| {
            let f = w.into_inner().map_err(|e| e.into_error())?;
            f.sync_all()?;
            std::fs::rename(&self.tmp, &self.path)
        })();
        if result.is_err() {
            let _ = std::fs::remove_file(&self.tmp);
        }
        result
    }
}

impl Drop for AtomicWriter {
    fn drop(&mut self) {
        if self.w.take().is_some() {
            let _ = std::fs::remove_file(&self.tmp);
        }
    }
}

/// Writes `bytes` to `path` atomically, creating the parent folder.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    let mut w = AtomicWriter::create(path)?;
    w.writer().write_all(bytes)?;
    w.commit()
}

/// Deserializes a number that JSON may hold as `null`: serde_json writes NaN and infinities
/// as `null`, so a value that can be non-finite must read `null` back (as NaN).
pub fn f64_or_nan<'de, D: serde::Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
    use serde::Deserialize;
    Ok(Option::<f64>::deserialize(d)?.unwrap_or(f64::NAN))
}

/// What an I/O error means to the person who named the file, in words (the system's own
/// text, "entity not found", says less).
pub fn plain(e: &std::io::Error) -> String {
    use std::io::ErrorKind as K;
    match e.kind() {
        K::NotFound => "does not exist".into(),
        K::IsADirectory => "is a folder, where a file was expected".into(),
        K::NotADirectory => "a part of the path is a file, where a folder was expected".into(),
        K::PermissionDenied => "permission denied".into(),
        K::StorageFull => "the disk is full".into(),
        K::UnexpectedEof => "the file ends early".into(),
        _ => e.to_string(),
    }
}

/// Paths in JSON, losslessly: a path that is valid UTF-8 is a string; one that is not (a
/// Unix file name may hold any bytes but `/` and NUL) is `{"unix_bytes": [..]}`, so a
/// summary never panics on it and never names a different file. Use with
/// `#[serde(with = "crate::io::lossless_path")]`.
pub mod lossless_path {
    use serde::{Deserialize, Deserializer, Serialize, Serializer};
    use std::path::{Path, PathBuf};

    #[derive(Serialize, Deserialize)]
    #[serde(untagged)]
    enum Repr {
        Text(String),
        Bytes { unix_bytes: Vec<u8> },
    }

    fn repr(p: &Path) -> Repr {
        match p.to_str() {
            Some(s) => Repr::Text(s.to_string()),
            None => Repr::Bytes {
                unix_bytes: p.as_os_str().as_encoded_bytes().to_vec(),
            },
        }
    }

    /// The JSON value of a path, for documents built with `json!`.
    pub fn value(p: &Path) -> serde_json::Value {
        serde_json::to_value(repr(p)).unwrap_or(serde_json::Value::Null)
    }

    pub fn serialize<S: Serializer>(p: &Path, s: S) -> Result<S::Ok, S::Error> {
        repr(p).serialize(s)
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<PathBuf, D::Error> {
        Ok(match Repr::deserialize(d)? {
            Repr::Text(s) => PathBuf::from(s),
            Repr::Bytes { unix_bytes } => bytes_to_path(unix_bytes),
        })
    }

    #[cfg(unix)]
    fn bytes_to_path(b: Vec<u8>) -> PathBuf {
        use std::os::unix::ffi::OsStringExt;
        PathBuf::from(std::ffi::OsString::from_vec(b))
    }

    #[cfg(not(unix))]
    fn bytes_to_path(b: Vec<u8>) -> PathBuf {
        PathBuf::from(String::from_utf8_lossy(&b).into_owned())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn atomic_write_replaces_whole_file_and_leaves_no_temporary() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("sub/a.csv");
        write_atomic(&p, b"one").unwrap();
        write_atomic(&p, b"two two").unwrap();
        assert_eq!(std::fs::read(&p).unwrap(), b"two two");
        let names: Vec<_> = std::fs::read_dir(p.parent().unwrap()).unwrap().collect();
        assert_eq!(names.len(), 1);
    }

    #[cfg(unix)]
    #[test]
    fn a_path_that_is_not_utf8_round_trips_through_json() {
        use std::os::unix::ffi::OsStrExt;
        #[derive(serde::Serialize, serde::Deserialize)]
        struct Doc {
            #[serde(with = "lossless_path")]
            p: PathBuf,
        }
        for raw in [&b"plain/a.mraw"[..], b"bad\xff/a\x80.mraw"] {
            let p = PathBuf::from(std::ffi::OsStr::from_bytes(raw));
            let text = serde_json::to_string(&Doc { p: p.clone() }).unwrap();
            let back: Doc = serde_json::from_str(&text).unwrap();
            assert_eq!(back.p, p, "{text}");
            assert_eq!(lossless_path::value(&p).is_string(), p.to_str().is_some());
        }
    }
}
