//! Autosave state machine and crash recovery.
//!
//! ```text
//!            edit()                 tick(): dirty long enough        write ok, no edit meanwhile
//!   Clean ----------> Dirty -----------------------------> Saving ----------------------------> Clean
//!                       ^                                    |  write ok but edited meanwhile -> Dirty
//!                       |          tick(): retry after delay v  write failed
//!                       +------------------------------- Failed(error)
//! ```
//!
//! A failed write is never reported clean: the state stays `Failed` (edits keep it failed, so the
//! error stays visible) until a later save succeeds. Both files are written with
//! [`ksi_core::io::write_atomic`] (temp file, fsync, rename), so a crash leaves either the old or
//! the new bytes, never a torn file.
//!
//! Files, for frame stem `<stem>`:
//! - `annotations/<stem>.json`: the annotation file, written when the document has been dirty for
//!   more than `delay`;
//! - `annotations/.<stem>.autosave.json`: the recovery journal, written first on every save and
//!   also when dirty for more than `journal_delay` (normally shorter); removed after a successful
//!   save of the annotation file. [`recover`] returns the newer of the two.
//!
//! **Never overwrite what another program wrote**: the autosave remembers the identity (length
//! and content hash, [`FileStamp`]) of the annotation file as loaded and as last written
//! ([`Autosave::track_file`]). Before each write it compares the file on disk with it; if another
//! process (e.g. `ksi segment`) changed the file meanwhile, the write is refused and the autosave
//! goes **journal-only** ([`SaveState::JournalOnly`]): edits keep going to the recovery journal,
//! the file is left as the other program wrote it, and the caller offers a merge
//! ([`crate::merge::merge_external`]) or a choice. An unreadable (e.g. truncated) file is handled
//! the same way ([`Autosave::hold`]): the edits are journaled, the file is not touched.

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant, SystemTime};

use ksi_core::{ImageAnnotations, Session};

use crate::error::{EditError, Result};

/// Default delay between the first unsaved edit and the save.
pub const DEFAULT_DELAY: Duration = Duration::from_millis(2000);
/// Default delay between the first unjournaled edit and the journal write.
pub const DEFAULT_JOURNAL_DELAY: Duration = Duration::from_millis(300);

/// Save state shown in the status bar.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum SaveState {
    /// Everything is on disk.
    Clean,
    /// Unsaved edits.
    Dirty,
    /// A save is in progress (between [`Autosave::begin_save`] and [`Autosave::finish_save`]).
    Saving,
    /// The last save failed (message); the edits are not on disk and will be retried.
    Failed(String),
    /// The annotation file is not written (why): edits go to the recovery journal only.
    JournalOnly(String),
}

/// Identity of an annotation file's content: its length and a hash of its bytes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct FileStamp {
    /// Length in bytes.
    pub len: u64,
    /// FNV-1a hash of the bytes.
    pub hash: u64,
}

impl FileStamp {
    /// The stamp of `bytes`.
    pub fn of_bytes(bytes: &[u8]) -> Self {
        let mut h: u64 = 0xcbf2_9ce4_8422_2325;
        for &b in bytes {
            h = (h ^ b as u64).wrapping_mul(0x0100_0000_01b3);
        }
        Self { len: bytes.len() as u64, hash: h }
    }

    /// The stamp of the file at `path`, `None` if it does not exist.
    pub fn of_file(path: &Path) -> Result<Option<Self>> {
        match std::fs::read(path) {
            Ok(b) => Ok(Some(Self::of_bytes(&b))),
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(None),
            Err(e) => Err(EditError::Invalid(format!("{}: {e}", path.display()))),
        }
    }
}

/// Where one frame's annotations and journal live.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct AutosavePaths {
    /// `annotations/<stem>.json`.
    pub file: PathBuf,
    /// `annotations/.<stem>.autosave.json`.
    pub journal: PathBuf,
}

impl AutosavePaths {
    /// Paths for frame `frame` of `session`.
    pub fn for_frame(session: &Session, frame: usize) -> Self {
        Self::for_file(session.annotation_path(frame))
    }

    /// Paths for an annotation file (journal next to it).
    pub fn for_file(file: PathBuf) -> Self {
        let stem = file.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
        let journal = file.with_file_name(format!(".{stem}.autosave.json"));
        Self { file, journal }
    }
}

/// Which file [`recover_with_source`] took.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RecoverySource {
    /// The annotation file.
    File,
    /// The recovery journal (newer than the file, or the file is missing or unreadable).
    Journal,
}

/// Autosave of one open document.
#[derive(Debug, Clone)]
pub struct Autosave {
    paths: AutosavePaths,
    delay: Duration,
    journal_delay: Duration,
    state: SaveState,
    edits: u64,
    saved: u64,
    journaled: u64,
    saving: Option<u64>,
    dirty_since: Option<Instant>,
    last_failure: Option<Instant>,
    last_revision: Option<u64>,
    /// The file as loaded / last written (`Some(None)`: it did not exist); `None`: not tracked.
    expected: Option<Option<FileStamp>>,
    /// Journal-only: why the annotation file is not written.
    hold: Option<String>,
}

impl Autosave {
    /// A clean autosave for `paths` with the default delays.
    pub fn new(paths: AutosavePaths) -> Self {
        Self::with_delays(paths, DEFAULT_DELAY, DEFAULT_JOURNAL_DELAY)
    }

    /// A clean autosave with explicit delays.
    pub fn with_delays(paths: AutosavePaths, delay: Duration, journal_delay: Duration) -> Self {
        Self {
            paths,
            delay,
            journal_delay,
            state: SaveState::Clean,
            edits: 0,
            saved: 0,
            journaled: 0,
            saving: None,
            dirty_since: None,
            last_failure: None,
            last_revision: None,
            expected: None,
            hold: None,
        }
    }

    /// Remembers the annotation file as it is on disk now: a later write is refused if the file
    /// has changed meanwhile (another program wrote it).
    pub fn track_file(&mut self) -> Result<()> {
        self.expected = Some(FileStamp::of_file(&self.paths.file)?);
        Ok(())
    }

    /// The file on disk differs from the one loaded or last written (tracked files only; a file
    /// that cannot be read counts as unchanged: the write then fails and says why).
    pub fn changed_on_disk(&self) -> bool {
        self.expected.is_some_and(|exp| FileStamp::of_file(&self.paths.file).is_ok_and(|now| now != exp))
    }

    /// Goes journal-only: the annotation file is not written (`why`), edits go to the journal.
    pub fn hold(&mut self, why: impl Into<String>) {
        let why = why.into();
        self.state = SaveState::JournalOnly(why.clone());
        self.hold = Some(why);
    }

    /// Why the autosave is journal-only, if it is.
    pub fn held(&self) -> Option<&str> {
        self.hold.as_deref()
    }

    /// Leaves journal-only mode and tracks the file as it is now (after a merge or a choice);
    /// the document stays dirty until the next save.
    pub fn release(&mut self, now: Instant) -> Result<()> {
        self.hold = None;
        self.track_file()?;
        self.state = SaveState::Dirty;
        self.dirty_since.get_or_insert(now);
        self.edits += 1;
        Ok(())
    }

    fn journal_only_error(&self, why: &str) -> EditError {
        EditError::JournalOnly {
            file: self.paths.file.display().to_string(),
            journal: self.paths.journal.display().to_string(),
            why: why.to_string(),
        }
    }

    /// The files written.
    pub fn paths(&self) -> &AutosavePaths {
        &self.paths
    }

    /// Current state.
    pub fn state(&self) -> &SaveState {
        &self.state
    }

    /// Whether every edit is on disk.
    pub fn is_clean(&self) -> bool {
        self.state == SaveState::Clean
    }

    /// Records an edit made at `now`.
    pub fn edit(&mut self, now: Instant) {
        self.edits += 1;
        self.dirty_since.get_or_insert(now);
        if self.state == SaveState::Clean {
            self.state = SaveState::Dirty;
        }
    }

    /// Calls [`Autosave::edit`] when the document's revision changed since the last call (the
    /// first call only records the revision).
    pub fn sync_revision(&mut self, revision: u64, now: Instant) {
        if self.last_revision.is_some_and(|r| r != revision) {
            self.edit(now);
        }
        self.last_revision = Some(revision);
    }

    /// Saves when due: writes the journal when dirty for more than `journal_delay`, and the
    /// annotation file when dirty for more than `delay` (after a failure, retries `delay` after
    /// it). Returns the result of the save if one was attempted.
    pub fn tick(&mut self, now: Instant, ann: &ImageAnnotations) -> Option<Result<()>> {
        let since = self.dirty_since?;
        if self.saving.is_some() {
            return None;
        }
        let age = now.saturating_duration_since(since);
        let retry_ok = self.last_failure.is_none_or(|t| now.saturating_duration_since(t) > self.delay);
        if age > self.delay && retry_ok && self.hold.is_none() {
            return Some(self.flush(now, ann));
        }
        if age > self.journal_delay && self.journaled < self.edits {
            let edits = self.edits;
            match write_json(&self.paths.journal, ann) {
                Ok(_) => self.journaled = edits,
                Err(e) => self.state = SaveState::Failed(format!("recovery journal: {e}")),
            }
        }
        None
    }

    /// Saves now (journal, then the annotation file), e.g. before switching frames or quitting.
    /// Journal-only (held, or the file changed on disk since it was tracked): writes the journal
    /// and returns [`EditError::JournalOnly`], leaving the file alone.
    pub fn flush(&mut self, now: Instant, ann: &ImageAnnotations) -> Result<()> {
        let token = self.begin_save();
        if let Err(e) = write_json(&self.paths.journal, ann) {
            self.finish_save(token, now, Some(e.to_string()));
            return Err(e);
        }
        self.journaled = token;
        if self.hold.is_none() && self.changed_on_disk() {
            self.hold = Some("another program changed the file since it was loaded".into());
        }
        if let Some(why) = self.hold.clone() {
            self.saving = None;
            self.state = SaveState::JournalOnly(why.clone());
            return Err(self.journal_only_error(&why));
        }
        let result = write_json(&self.paths.file, ann);
        if let Ok(stamp) = &result
            && self.expected.is_some()
        {
            self.expected = Some(Some(*stamp));
        }
        let msg = result.as_ref().err().map(|e| e.to_string());
        self.finish_save(token, now, msg);
        result.map(|_| ())
    }

    /// Marks a save as started (for a save done on another thread) and returns its token.
    pub fn begin_save(&mut self) -> u64 {
        self.saving = Some(self.edits);
        self.state = SaveState::Saving;
        self.edits
    }

    /// Ends the save `token` started at [`Autosave::begin_save`]: `error` is `None` when both
    /// files were written. Clean only if no edit happened since `begin_save`.
    pub fn finish_save(&mut self, token: u64, now: Instant, error: Option<String>) {
        self.saving = None;
        match error {
            Some(e) => {
                self.state = SaveState::Failed(e);
                self.last_failure = Some(now);
            }
            None => {
                self.saved = self.saved.max(token);
                self.last_failure = None;
                if self.saved >= self.edits {
                    self.state = SaveState::Clean;
                    self.dirty_since = None;
                    let _ = std::fs::remove_file(&self.paths.journal);
                } else {
                    self.state = SaveState::Dirty;
                    self.dirty_since = Some(now);
                }
            }
        }
    }
}

/// Writes `ann` atomically; returns the stamp of the bytes written.
fn write_json(path: &Path, ann: &ImageAnnotations) -> Result<FileStamp> {
    ann.check(path)?;
    let mut bytes = serde_json::to_vec_pretty(ann).map_err(|e| EditError::Invalid(format!("{}: {e}", path.display())))?;
    bytes.push(b'\n');
    ksi_core::io::write_atomic(path, &bytes)?;
    Ok(FileStamp::of_bytes(&bytes))
}

/// The newer of the annotation file and the recovery journal of frame `frame` (whichever reads
/// and validates; the journal wins ties), `None` if neither does.
pub fn recover(session: &Session, frame: usize) -> Option<ImageAnnotations> {
    recover_with_source(session, frame).map(|(a, _)| a)
}

/// Like [`recover`], also telling which file was taken.
pub fn recover_with_source(session: &Session, frame: usize) -> Option<(ImageAnnotations, RecoverySource)> {
    let paths = AutosavePaths::for_frame(session, frame);
    let size = session.frame_size(frame);
    let load = |p: &Path| -> Option<(ImageAnnotations, SystemTime)> {
        let a = ImageAnnotations::read(p).ok()?;
        if (a.width, a.height) != size {
            return None;
        }
        let t = std::fs::metadata(p).and_then(|m| m.modified()).unwrap_or(SystemTime::UNIX_EPOCH);
        Some((a, t))
    };
    match (load(&paths.file), load(&paths.journal)) {
        (Some((f, tf)), Some((j, tj))) => Some(if tj >= tf { (j, RecoverySource::Journal) } else { (f, RecoverySource::File) }),
        (Some((f, _)), None) => Some((f, RecoverySource::File)),
        (None, Some((j, _))) => Some((j, RecoverySource::Journal)),
        (None, None) => None,
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use ksi_core::Class;
    use ksi_core::annotation::{Instance, Source};
    use ksi_core::camera::Camera;
    use ksi_core::mask::Mask;
    use ksi_core::session::{Frame, SessionMeta, SessionSource};

    pub(crate) fn session(dir: &Path, frames: usize) -> Session {
        let source = SessionSource { kind: "images".into(), uri: None, generator: None, seed: None, description: None };
        let mut meta = SessionMeta::new("t", Camera::pinhole(32, 24, 30.0, 30.0, 16.0, 12.0), source);
        meta.frames = (0..frames).map(|i| Frame { timestamp: i as f64, image: format!("images/{i:06}.png"), depth: None }).collect();
        Session::create(dir, meta).expect("session")
    }

    pub(crate) fn content(seed: u32) -> ImageAnnotations {
        let mut a = ImageAnnotations::new("images/000000.png", 32, 24);
        for k in 0..6u32 {
            let mut m = Mask::new(32, 24);
            for r in 0..24 {
                for c in 0..32 {
                    if (c * 7 + r * 3 + k * 5 + seed * 11) % 13 < 4 {
                        m.set(c as i64, r as i64, true);
                    }
                }
            }
            a.instances.push(Instance::from_mask(k + 1, Class::Trunk, Some((seed * 100 + k) as u64), Source::Manual, &m));
        }
        a
    }

    #[test]
    fn dirty_then_saved_after_delay_and_journal_removed() {
        let dir = tempfile::tempdir().expect("tmp");
        let s = session(dir.path(), 2);
        let paths = AutosavePaths::for_frame(&s, 1);
        assert!(paths.journal.ends_with("annotations/.000001.autosave.json"));
        let mut au = Autosave::with_delays(paths.clone(), Duration::from_millis(100), Duration::from_millis(10));
        let t0 = Instant::now();
        let a = content(1);
        assert!(au.tick(t0, &a).is_none() && au.is_clean());
        au.edit(t0);
        assert_eq!(au.state(), &SaveState::Dirty);
        assert!(au.tick(t0 + Duration::from_millis(50), &a).is_none());
        assert!(paths.journal.exists() && !paths.file.exists(), "journal first");
        assert_eq!(recover_with_source(&s, 1).map(|x| x.1), Some(RecoverySource::Journal));
        au.edit(t0 + Duration::from_millis(60));
        au.tick(t0 + Duration::from_millis(101), &a).expect("due").expect("saved");
        assert!(au.is_clean());
        assert!(paths.file.exists() && !paths.journal.exists());
        assert_eq!(ImageAnnotations::read(&paths.file).expect("read"), a);
        assert_eq!(recover(&s, 1), Some(a));
        assert_eq!(recover(&s, 0), None);
    }

    #[test]
    fn a_write_by_another_program_is_never_overwritten() {
        let dir = tempfile::tempdir().expect("tmp");
        let s = session(dir.path(), 1);
        let paths = AutosavePaths::for_frame(&s, 0);
        s.write_annotations(0, &content(1)).expect("write");
        let mut au = Autosave::new(paths.clone());
        au.track_file().expect("track");
        let t0 = Instant::now();
        // My save works and is tracked: a second one is no conflict.
        au.edit(t0);
        au.flush(t0, &content(2)).expect("first save");
        au.edit(t0);
        au.flush(t0, &content(3)).expect("second save");
        assert!(!au.changed_on_disk());
        // Another program writes the file; my next save must not overwrite it.
        s.write_annotations(0, &content(4)).expect("theirs");
        let theirs = std::fs::read(&paths.file).expect("read");
        assert!(au.changed_on_disk());
        au.edit(t0);
        let e = au.flush(t0, &content(5)).expect_err("journal only");
        assert!(matches!(e, EditError::JournalOnly { .. }), "{e}");
        assert!(e.to_string().contains("another program"), "{e}");
        assert!(matches!(au.state(), SaveState::JournalOnly(_)));
        assert_eq!(std::fs::read(&paths.file).expect("read"), theirs, "their bytes stay");
        assert_eq!(ImageAnnotations::read(&paths.journal).expect("journal"), content(5), "my edits are in the journal");
        // Later edits keep going to the journal only, never to the file.
        au.edit(t0);
        assert!(au.tick(t0 + Duration::from_secs(10), &content(6)).is_none());
        assert_eq!(std::fs::read(&paths.file).expect("read"), theirs);
        assert_eq!(ImageAnnotations::read(&paths.journal).expect("journal"), content(6));
        // Released (after a merge or a choice): saving works again.
        au.release(t0).expect("release");
        au.flush(t0, &content(7)).expect("save after release");
        assert!(au.is_clean());
        assert_eq!(ImageAnnotations::read(&paths.file).expect("read"), content(7));
    }

    #[test]
    fn failed_write_is_never_clean() {
        let dir = tempfile::tempdir().expect("tmp");
        let s = session(dir.path(), 1);
        let paths = AutosavePaths::for_frame(&s, 0);
        // The target is a (non-empty) directory: the rename cannot replace it.
        std::fs::create_dir_all(paths.file.join("blocker")).expect("mkdir");
        let mut au = Autosave::with_delays(paths.clone(), Duration::from_millis(10), Duration::from_millis(1));
        let t0 = Instant::now();
        au.edit(t0);
        let r = au.tick(t0 + Duration::from_millis(11), &content(2)).expect("attempted");
        assert!(r.is_err());
        assert!(matches!(au.state(), SaveState::Failed(_)), "{:?}", au.state());
        assert!(!au.is_clean());
        // No immediate retry; a later edit keeps it failed.
        assert!(au.tick(t0 + Duration::from_millis(12), &content(2)).is_none());
        au.edit(t0 + Duration::from_millis(13));
        assert!(matches!(au.state(), SaveState::Failed(_)));
        // The journal still holds the edits, so a crash now recovers them.
        assert_eq!(recover(&s, 0), Some(content(2)));
        // Retry after the delay fails again; once the obstacle is gone the save succeeds.
        assert!(au.tick(t0 + Duration::from_millis(30), &content(2)).expect("retry").is_err());
        assert!(!au.is_clean());
        std::fs::remove_dir_all(&paths.file).expect("rm");
        au.tick(t0 + Duration::from_millis(50), &content(2)).expect("retry").expect("ok");
        assert!(au.is_clean());
        // An invalid document (duplicate id) fails validation and is not clean either.
        let mut bad = content(3);
        bad.instances[1].id = 1;
        au.edit(t0 + Duration::from_millis(60));
        assert!(au.flush(t0 + Duration::from_millis(61), &bad).is_err());
        assert!(!au.is_clean());
        assert_eq!(ImageAnnotations::read(&paths.file).expect("old file intact"), content(2));
    }

    #[test]
    fn edit_during_background_save_stays_dirty() {
        let dir = tempfile::tempdir().expect("tmp");
        let mut au = Autosave::new(AutosavePaths::for_file(dir.path().join("annotations/a.json")));
        let t0 = Instant::now();
        au.sync_revision(5, t0);
        assert!(au.is_clean());
        au.sync_revision(6, t0);
        let token = au.begin_save();
        assert_eq!(au.state(), &SaveState::Saving);
        au.edit(t0);
        au.finish_save(token, t0, None);
        assert_eq!(au.state(), &SaveState::Dirty);
        let token = au.begin_save();
        au.finish_save(token, t0, None);
        assert!(au.is_clean());
    }

    #[test]
    fn recovery_picks_the_newer_file() {
        let dir = tempfile::tempdir().expect("tmp");
        let s = session(dir.path(), 1);
        let paths = AutosavePaths::for_frame(&s, 0);
        s.write_annotations(0, &content(1)).expect("file");
        std::thread::sleep(Duration::from_millis(20));
        write_json(&paths.journal, &content(2)).expect("journal");
        let set = |p: &Path, t: SystemTime| std::fs::File::options().write(true).open(p).and_then(|f| f.set_modified(t)).expect("mtime");
        let now = SystemTime::now();
        set(&paths.file, now - Duration::from_secs(10));
        set(&paths.journal, now);
        assert_eq!(recover_with_source(&s, 0), Some((content(2), RecoverySource::Journal)));
        set(&paths.file, now + Duration::from_secs(10));
        assert_eq!(recover_with_source(&s, 0), Some((content(1), RecoverySource::File)));
        // A corrupt journal is ignored; a corrupt file falls back to the journal.
        std::fs::write(&paths.journal, b"{ torn").expect("w");
        assert_eq!(recover_with_source(&s, 0), Some((content(1), RecoverySource::File)));
        write_json(&paths.journal, &content(2)).expect("journal");
        std::fs::write(&paths.file, b"{ torn").expect("w");
        assert_eq!(recover_with_source(&s, 0), Some((content(2), RecoverySource::Journal)));
    }

    const CHILD_ENV: &str = "KSI_ANNOTATE_CORE_CRASH_CHILD_DIR";

    /// Child half of `crash_safety_under_kill_9`: does nothing unless started by it.
    #[test]
    fn crash_child_autosave_loop() {
        let Some(dir) = std::env::var_os(CHILD_ENV) else { return };
        let paths = AutosavePaths::for_file(PathBuf::from(dir).join("annotations/000000.json"));
        let mut au = Autosave::with_delays(paths, Duration::ZERO, Duration::ZERO);
        let contents = [content(1), content(2)];
        for k in 0.. {
            au.edit(Instant::now());
            au.flush(Instant::now(), &contents[k % 2]).expect("save");
        }
    }

    #[test]
    fn crash_safety_under_kill_9() {
        let dir = tempfile::tempdir().expect("tmp");
        let s = session(dir.path(), 1);
        let paths = AutosavePaths::for_frame(&s, 0);
        let exe = std::env::current_exe().expect("exe");
        let contents = [content(1), content(2)];
        let mut rng = std::time::SystemTime::now().duration_since(SystemTime::UNIX_EPOCH).map(|d| d.as_nanos() as u64).unwrap_or(1) | 1;
        let mut seen = [false; 2];
        for round in 0..10 {
            let mut child = std::process::Command::new(&exe)
                .args(["--exact", "autosave::tests::crash_child_autosave_loop", "--test-threads=1", "--nocapture"])
                .env(CHILD_ENV, dir.path())
                .stdout(std::process::Stdio::null())
                .stderr(std::process::Stdio::null())
                .spawn()
                .expect("spawn");
            let start = Instant::now();
            while !paths.file.exists() {
                assert!(start.elapsed() < Duration::from_secs(10), "child never wrote");
                std::thread::sleep(Duration::from_millis(1));
            }
            rng ^= rng << 13;
            rng ^= rng >> 7;
            rng ^= rng << 17;
            std::thread::sleep(Duration::from_micros(2_000 + rng % 60_000));
            child.kill().expect("kill -9");
            let status = child.wait().expect("wait");
            assert!(!status.success(), "round {round}: child exited on its own: {status}");
            let on_disk = ImageAnnotations::read(&paths.file).unwrap_or_else(|e| panic!("round {round}: {e}"));
            let k = contents.iter().position(|c| *c == on_disk).unwrap_or_else(|| panic!("round {round}: unknown content"));
            seen[k] = true;
            let rec = recover(&s, 0).expect("recover");
            assert!(contents.contains(&rec), "round {round}: recovered content is neither");
        }
        eprintln!("contents seen after kills: {seen:?}");
    }
}
