//! What a batch has finished: per-shard journals and the merged `manifest.json`.
//!
//! Takes: the frames of a [`Batch`] and the output folder. Produces, under `DIR/`:
//!
//! - `manifest.d/shard-IIII-of-NNNN.jsonl`: one journal per shard, one JSON line appended
//!   per finished frame, after its file has been renamed into place. Appending is O(1) per
//!   frame however long the shard; a line cut short by a kill is ignored when read (that
//!   frame is simply rendered again). Shards never write each other's journals.
//! - `manifest.json`: every finished frame of the batch in the batch's order — its
//!   identity, file, settings, the camera and size it was rendered with, its SHA-256 and
//!   length — plus counts. It is a pure function of the job file and the journals (no
//!   times, no shard numbers), so the union of N shards writes the same bytes as one
//!   unsharded run, and any process may rewrite it: each shard merges when it finishes,
//!   re-reading the journals until they did not change while it wrote (the last writer
//!   always saw every journal line written before its write).
//!
//! Resume: a frame is done when some journal (or the previous manifest) records its spec
//! hash and the file on disk has the recorded length and SHA-256; anything else is
//! rendered again. A changed job setting changes the spec hash, so its frames are redone.

use super::digest::sha256_hex;
use super::jobs::{Batch, Frame, FrameSpec};
use crate::error::{Error, Result};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::io::Write;
use std::path::{Path, PathBuf};

/// The manifest's format tag.
pub const FORMAT: &str = "specula-batch-manifest/1";

/// The camera and size a frame was rendered with.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Resolved {
    pub width: u32,
    pub height: u32,
    pub exposure: f32,
    pub tonemap: String,
    pub eye: [f32; 3],
    pub target: [f32; 3],
    pub up: [f32; 3],
    pub fov_y: f32,
    pub near: f32,
}

/// One finished frame.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Entry {
    #[serde(flatten)]
    pub spec: FrameSpec,
    pub resolved: Resolved,
    pub spec_sha256: String,
    /// SHA-256 of the file's bytes.
    pub sha256: String,
    pub bytes: u64,
}

/// A journal line: the entry, who rendered it and how long it took (journals only; the
/// manifest leaves out what differs between runs).
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct JournalLine {
    pub entry: Entry,
    pub shard: String,
    pub seconds: f64,
}

/// Frames of one job in the manifest.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct JobCount {
    pub name: String,
    pub frames: usize,
    pub done: usize,
}

/// `DIR/manifest.json`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Manifest {
    pub format: String,
    pub specula: String,
    /// The job file's name (not its path: shards may see it at different paths).
    pub jobs_file: String,
    pub jobs_sha256: String,
    pub frames_total: usize,
    pub frames_done: usize,
    pub complete: bool,
    pub jobs: Vec<JobCount>,
    pub frames: Vec<Entry>,
}

pub fn manifest_path(out: &Path) -> PathBuf {
    out.join("manifest.json")
}

pub fn journal_dir(out: &Path) -> PathBuf {
    out.join("manifest.d")
}

pub fn journal_path(out: &Path, index: u32, count: u32) -> PathBuf {
    journal_dir(out).join(format!("shard-{index:04}-of-{count:04}.jsonl"))
}

/// Entries recorded so far, by (job, frame).
#[derive(Default, Debug)]
pub struct Known {
    by_frame: BTreeMap<(String, u32), Vec<Entry>>,
    /// Lines that did not parse (a journal cut short by a kill).
    pub skipped_lines: usize,
}

impl Known {
    fn add(&mut self, e: Entry) {
        self.by_frame
            .entry((e.spec.job.clone(), e.spec.frame))
            .or_default()
            .push(e);
    }

    /// Recorded entries of `frame` with its current spec hash, whose file has the recorded
    /// length; the first by hash (equal specs give equal files, so they agree anyway).
    pub fn present(&self, out: &Path, frame: &Frame) -> Option<&Entry> {
        let key = (frame.spec.job.clone(), frame.spec.frame);
        let len = std::fs::metadata(out.join(&frame.spec.file))
            .ok()
            .filter(|m| m.is_file())?
            .len();
        self.by_frame
            .get(&key)?
            .iter()
            .filter(|e| e.spec_sha256 == frame.spec_sha256 && e.bytes == len)
            .min_by(|a, b| a.sha256.cmp(&b.sha256))
    }

    /// Is `frame` on disk and complete: recorded, same length, same SHA-256?
    pub fn is_done(&self, out: &Path, frame: &Frame) -> bool {
        let Some(e) = self.present(out, frame) else {
            return false;
        };
        std::fs::read(out.join(&frame.spec.file)).is_ok_and(|b| sha256_hex(&b) == e.sha256)
    }
}

/// Journal files, sorted by name, with their lengths (what a merge read).
fn snapshot(out: &Path) -> Vec<(PathBuf, u64)> {
    let mut v: Vec<(PathBuf, u64)> = std::fs::read_dir(journal_dir(out))
        .into_iter()
        .flatten()
        .filter_map(|e| e.ok())
        .map(|e| e.path())
        .filter(|p| p.extension().is_some_and(|x| x == "jsonl"))
        .filter_map(|p| std::fs::metadata(&p).ok().map(|m| (p, m.len())))
        .collect();
    v.sort();
    v
}

/// Read every journal and the previous manifest.
pub fn read_known(out: &Path) -> Known {
    let mut known = Known::default();
    for (p, _) in snapshot(out) {
        let Ok(text) = std::fs::read(&p) else {
            continue;
        };
        for line in text.split(|b| *b == b'\n').filter(|l| !l.is_empty()) {
            match serde_json::from_slice::<JournalLine>(line) {
                Ok(j) => known.add(j.entry),
                Err(_) => known.skipped_lines += 1,
            }
        }
    }
    if let Ok(text) = std::fs::read(manifest_path(out))
        && let Ok(m) = serde_json::from_slice::<Manifest>(&text)
    {
        for e in m.frames {
            known.add(e);
        }
    }
    known
}

/// An open journal (appending).
pub struct Journal {
    path: PathBuf,
    file: std::fs::File,
    /// The file ended in the middle of a line (a kill cut it short): end that line first.
    torn: bool,
}

impl Journal {
    pub fn open(path: PathBuf) -> Result<Journal> {
        if let Some(dir) = path.parent() {
            std::fs::create_dir_all(dir)
                .map_err(|e| Error::file(dir, format!("cannot create: {e}")))?;
        }
        let file = std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(&path)
            .map_err(|e| Error::file(&path, format!("cannot open the journal: {e}")))?;
        let torn = !ends_with_newline(&path);
        Ok(Journal { path, file, torn })
    }

    /// Append one line in one write (appends of one line are not interleaved).
    pub fn append(&mut self, line: &JournalLine) -> Result<()> {
        let mut buf = serde_json::to_vec(line).expect("a journal line serialises");
        buf.push(b'\n');
        if std::mem::take(&mut self.torn) {
            buf.insert(0, b'\n');
        }
        self.file
            .write_all(&buf)
            .map_err(|e| Error::file(&self.path, format!("cannot write the journal: {e}")))
    }
}

/// True for an empty file too.
fn ends_with_newline(path: &Path) -> bool {
    use std::io::{Read, Seek, SeekFrom};
    let Ok(mut f) = std::fs::File::open(path) else {
        return true;
    };
    let mut last = [0u8; 1];
    f.seek(SeekFrom::End(-1)).is_err() || (f.read_exact(&mut last).is_ok() && last[0] == b'\n')
}

/// The manifest of `batch` from what is known.
pub fn build(batch: &Batch, out: &Path, known: &Known) -> Manifest {
    let mut frames = Vec::new();
    let mut jobs = Vec::new();
    for job in &batch.jobs {
        let mut done = 0;
        for f in &batch.frames[job.first..job.first + job.count] {
            if let Some(e) = known.present(out, f) {
                frames.push(e.clone());
                done += 1;
            }
        }
        jobs.push(JobCount {
            name: job.name.clone(),
            frames: job.count,
            done,
        });
    }
    let jobs_file = batch
        .path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    Manifest {
        format: FORMAT.into(),
        specula: env!("CARGO_PKG_VERSION").into(),
        jobs_file,
        jobs_sha256: batch.sha256.clone(),
        frames_total: batch.frames.len(),
        frames_done: frames.len(),
        complete: frames.len() == batch.frames.len(),
        jobs,
        frames,
    }
}

/// Merge the journals into `DIR/manifest.json` (see the module doc for why this loop ends
/// with every finished frame in the file). Returns the manifest written.
pub fn merge(batch: &Batch, out: &Path) -> Result<Manifest> {
    let mut manifest;
    let mut tries = 0;
    loop {
        let before = snapshot(out);
        let known = read_known(out);
        manifest = build(batch, out, &known);
        let mut text = serde_json::to_vec_pretty(&manifest).expect("a manifest serialises");
        text.push(b'\n');
        let path = manifest_path(out);
        let same = std::fs::read(&path).is_ok_and(|old| old == text);
        if !same {
            crate::output::write_atomic(&path, &text)?;
        }
        tries += 1;
        if snapshot(out) == before || tries >= 50 {
            break;
        }
    }
    Ok(manifest)
}
