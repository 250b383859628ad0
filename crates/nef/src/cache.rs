//! On-disk decoder cache, like Nengo's: entries keyed by a SHA-256 digest of everything the solve
//! depends on (neuron model, gains, biases, encoders, radius, eval points, targets,
//! regularisation). Entries are written to a temporary file and renamed, so a concurrent reader
//! never sees a partial entry; every entry carries its key and a checksum, so a corrupt or
//! mismatched entry is ignored (recomputed and overwritten), never trusted.
//!
//! What the checksum protects against: **corruption** — a truncated, half-written or bit-flipped
//! file, or an entry written for another key — not **tampering**: the checksum is a plain
//! SHA-256 of the entry, with no secret, so whoever can write the cache directory can write an
//! entry that verifies. Keep the directory as private as the results you trust it with.
//!
//! An unusable directory (the path is a file, or a directory that cannot be written) costs only
//! speed, every solve is cold, and is said once per process on stderr
//! ([`DecoderCache::put`]), so it does not go unnoticed run after run.
//!
//! Location: `$SCPG_DECODER_CACHE_DIR`, else `$XDG_CACHE_HOME/scpg/decoders`, else
//! `$HOME/.cache/scpg/decoders`. Disable with `SCPG_NO_DECODER_CACHE=1` or
//! [`crate::CachePolicy::Disabled`].

use sha2::{Digest, Sha256};
use std::fs;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::Once;

/// The once-per-process warning about an unusable cache directory.
static UNUSABLE_WARNING: Once = Once::new();

const MAGIC: &[u8; 8] = b"SCPGDEC1";

/// A directory of cached decoder solves.
#[derive(Debug, Clone)]
pub struct DecoderCache {
    dir: PathBuf,
}

/// Incremental builder of a cache key.
#[derive(Clone, Default)]
pub struct KeyHasher(Sha256);

impl KeyHasher {
    /// A fresh key hasher (the format version is mixed in).
    pub fn new() -> Self {
        let mut h = Sha256::new();
        h.update(b"nef-decoder-key-v1");
        KeyHasher(h)
    }
    /// Adds a string (length-prefixed).
    pub fn str(&mut self, s: &str) -> &mut Self {
        self.0.update((s.len() as u64).to_le_bytes());
        self.0.update(s.as_bytes());
        self
    }
    /// Adds an integer.
    pub fn u64(&mut self, v: u64) -> &mut Self {
        self.0.update(v.to_le_bytes());
        self
    }
    /// Adds floats bit-exactly (length-prefixed).
    pub fn f64s(&mut self, v: &[f64]) -> &mut Self {
        self.0.update((v.len() as u64).to_le_bytes());
        for x in v {
            self.0.update(x.to_bits().to_le_bytes());
        }
        self
    }
    /// The 32-byte digest.
    pub fn finish(self) -> [u8; 32] {
        self.0.finalize().into()
    }
}

fn hex(key: &[u8; 32]) -> String {
    key.iter().map(|b| format!("{b:02x}")).collect()
}

impl DecoderCache {
    /// A cache in `dir` (created on first write).
    pub fn new(dir: impl Into<PathBuf>) -> Self {
        DecoderCache { dir: dir.into() }
    }

    /// The cache the environment asks for, or `None` when disabled or no location is known.
    pub fn from_env() -> Option<Self> {
        if std::env::var_os("SCPG_NO_DECODER_CACHE").is_some_and(|v| !v.is_empty() && v != "0") {
            return None;
        }
        if let Some(d) = std::env::var_os("SCPG_DECODER_CACHE_DIR") {
            return Some(Self::new(d));
        }
        if let Some(d) = std::env::var_os("XDG_CACHE_HOME") {
            return Some(Self::new(Path::new(&d).join("scpg").join("decoders")));
        }
        std::env::var_os("HOME")
            .map(|h| Self::new(Path::new(&h).join(".cache").join("scpg").join("decoders")))
    }

    /// The cache directory.
    pub fn dir(&self) -> &Path {
        &self.dir
    }

    fn path(&self, key: &[u8; 32]) -> PathBuf {
        self.dir.join(format!("{}.dec", hex(key)))
    }

    /// Reads an entry of `rows × cols` values; `None` if absent, corrupt or for another key.
    pub fn get(&self, key: &[u8; 32], rows: usize, cols: usize) -> Option<Vec<f64>> {
        let bytes = fs::read(self.path(key)).ok()?;
        let n = rows * cols;
        let body_len = 8 + 32 + 16 + 8 * n;
        if bytes.len() != body_len + 32 || &bytes[..8] != MAGIC || &bytes[8..40] != key {
            return None;
        }
        let r = u64::from_le_bytes(bytes[40..48].try_into().ok()?) as usize;
        let c = u64::from_le_bytes(bytes[48..56].try_into().ok()?) as usize;
        if r != rows || c != cols {
            return None;
        }
        let sum: [u8; 32] = Sha256::digest(&bytes[..body_len]).into();
        if sum[..] != bytes[body_len..] {
            return None;
        }
        let data: Vec<f64> = bytes[56..body_len]
            .chunks_exact(8)
            .map(|b| f64::from_le_bytes(b.try_into().unwrap()))
            .collect();
        data.iter().all(|x| x.is_finite()).then_some(data)
    }

    /// Writes an entry atomically (temporary file + rename). Errors are returned, not fatal;
    /// the first failure of a process is also said on stderr, once (the cache directory is
    /// unusable: every later build of this process and of the next runs is cold).
    pub fn put(
        &self,
        key: &[u8; 32],
        rows: usize,
        cols: usize,
        data: &[f64],
    ) -> std::io::Result<()> {
        self.write_entry(key, rows, cols, data).inspect_err(|e| {
            UNUSABLE_WARNING.call_once(|| {
                eprintln!(
                    "warning: decoder cache {} is not usable ({e}): decoders are solved cold on \
                     every run; set SCPG_DECODER_CACHE_DIR to a writable directory, or \
                     SCPG_NO_DECODER_CACHE=1 to turn the cache off",
                    self.dir.display()
                )
            })
        })
    }

    fn write_entry(
        &self,
        key: &[u8; 32],
        rows: usize,
        cols: usize,
        data: &[f64],
    ) -> std::io::Result<()> {
        fs::create_dir_all(&self.dir)?;
        let mut bytes = Vec::with_capacity(56 + 8 * data.len() + 32);
        bytes.extend_from_slice(MAGIC);
        bytes.extend_from_slice(key);
        bytes.extend_from_slice(&(rows as u64).to_le_bytes());
        bytes.extend_from_slice(&(cols as u64).to_le_bytes());
        for x in data {
            bytes.extend_from_slice(&x.to_le_bytes());
        }
        let sum: [u8; 32] = Sha256::digest(&bytes).into();
        bytes.extend_from_slice(&sum);
        let nanos = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map_or(0, |d| d.as_nanos());
        let tmp = self.dir.join(format!(
            ".{}.{}.{}.tmp",
            hex(key),
            std::process::id(),
            nanos
        ));
        {
            let mut f = fs::File::create(&tmp)?;
            f.write_all(&bytes)?;
            f.sync_all().ok();
        }
        fs::rename(&tmp, self.path(key)).inspect_err(|_| {
            let _ = fs::remove_file(&tmp);
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trip_and_corruption_is_rejected() {
        let dir = std::env::temp_dir().join(format!("nef-cache-test-{}", std::process::id()));
        let cache = DecoderCache::new(&dir);
        let mut h = KeyHasher::new();
        h.str("abc").f64s(&[1.0, 2.0]);
        let key = h.finish();
        let data = vec![1.5, -2.25, 3.0, 4.0, 5.0, 6.0];
        cache.put(&key, 3, 2, &data).unwrap();
        assert_eq!(cache.get(&key, 3, 2).unwrap(), data);
        assert!(cache.get(&key, 2, 3).is_none(), "shape mismatch must miss");
        // flip one data byte: checksum must reject it
        let p = cache.path(&key);
        let mut bytes = fs::read(&p).unwrap();
        bytes[60] ^= 0x40;
        fs::write(&p, &bytes).unwrap();
        assert!(cache.get(&key, 3, 2).is_none());
        // truncated file
        fs::write(&p, &bytes[..20]).unwrap();
        assert!(cache.get(&key, 3, 2).is_none());
        // another key stored under this key's name
        let mut h2 = KeyHasher::new();
        h2.str("other");
        let other = h2.finish();
        cache.put(&other, 3, 2, &data).unwrap();
        fs::copy(cache.path(&other), &p).unwrap();
        assert!(cache.get(&key, 3, 2).is_none());
        fs::remove_dir_all(&dir).ok();
    }
}
