//! Background jobs (propagation, export, model pre-labelling): started on a thread, polled every
//! frame; the window stays responsive meanwhile.

use super::*;

pub(super) enum JobResult {
    Propagated(Result<Vec<ForwardStep>, String>, Vec<(usize, FrameSummary)>),
    Exported(Result<String, String>),
    /// The model's predictions for `frame`, and the model itself back from the thread.
    PreLabelled {
        frame: usize,
        predictions: Result<Vec<crate::prelabel::Prediction>, String>,
        labeler: Box<dyn PreLabeler>,
        took: Duration,
    },
}

pub(super) struct Job {
    pub(super) label: String,
    pub(super) progress: Arc<(AtomicUsize, AtomicUsize)>,
    pub(super) rx: mpsc::Receiver<JobResult>,
}

impl AnnotatorApp {
    pub(super) fn start_propagation(&mut self) -> Result<(), String> {
        if !self.jobs.is_empty() {
            return Err("a background job is still running".into());
        }
        if self.doc.annotations().instances.is_empty() {
            return Err("nothing to propagate: this frame has no instances".into());
        }
        if self.frame + 1 >= self.session.len() {
            return Err("this is the last frame".into());
        }
        // Tracks let the merge recognise instances already in the target frames.
        let first = self.stats.max_track.max(self.doc.annotations().instances.iter().filter_map(|i| i.track_id).max()).map_or(1, |t| t + 1);
        self.doc.assign_missing_track_ids(first).map_err(|e| e.to_string())?;
        self.flush()?;
        let session = self.session.clone();
        let start = self.doc.annotations().clone();
        let (from, steps) = (self.frame, self.prop_steps);
        let progress = Arc::new((AtomicUsize::new(0), AtomicUsize::new(steps)));
        let (tx, rx) = mpsc::channel();
        let p2 = progress.clone();
        std::thread::spawn(move || {
            let r = ksi_annotate_core::propagate_forward(&session, from, &start, steps, &PropagateOptions::default(), |d, t| {
                p2.0.store(d, Ordering::Relaxed);
                p2.1.store(t, Ordering::Relaxed);
            });
            let mut summaries = Vec::new();
            if let Ok(st) = &r {
                for s in st {
                    if let Some(a) = ksi_annotate_core::recover(&session, s.frame) {
                        summaries.push((s.frame, FrameSummary::of(&a)));
                    }
                }
            }
            let _ = tx.send(JobResult::Propagated(r.map_err(|e| e.to_string()), summaries));
        });
        self.jobs.push(Job { label: format!("propagating to {steps} frame(s)"), progress, rx });
        Ok(())
    }

    pub(super) fn start_export(&mut self) -> Result<(), String> {
        if !self.jobs.is_empty() {
            return Err("a background job is still running".into());
        }
        if self.export_dir.trim().is_empty() {
            return Err("choose an export folder first".into());
        }
        self.flush()?;
        let out = PathBuf::from(self.export_dir.trim());
        let root = self.session.root().to_path_buf();
        let fmt = if self.export_yolo { "yolo" } else { "coco" };
        let (tx, rx) = mpsc::channel();
        std::thread::spawn(move || {
            let r = ksi_dataset::export_cmd(fmt, &[root], &out, &ksi_dataset::ExportOptions::default(), None).map_err(|e| e.to_string());
            let _ = tx.send(JobResult::Exported(r));
        });
        self.jobs.push(Job {
            label: format!("exporting {} to {}", fmt.to_uppercase(), self.export_dir.trim()),
            progress: Arc::new((AtomicUsize::new(0), AtomicUsize::new(0))),
            rx,
        });
        Ok(())
    }

    /// Waits for running background jobs to finish (tests, the benchmark).
    pub fn wait_for_jobs(&mut self, timeout: Duration) -> bool {
        let t0 = Instant::now();
        while self.busy() {
            self.poll_jobs();
            if t0.elapsed() > timeout {
                return false;
            }
            std::thread::sleep(Duration::from_millis(5));
        }
        true
    }

    pub(super) fn poll_jobs(&mut self) {
        if let Some(rx) = &self.stats_rx
            && let Ok(mut frames) = rx.try_recv()
        {
            // The open frame's summary comes from the document (it may have unsaved edits).
            if self.frame < frames.len() {
                frames[self.frame] = FrameSummary::of(self.doc.annotations());
            }
            self.frames = frames;
            self.stats_rx = None;
            self.refresh_stats();
        }
        let mut done = Vec::new();
        for (k, j) in self.jobs.iter().enumerate() {
            match j.rx.try_recv() {
                Ok(r) => done.push((k, Some(r))),
                Err(mpsc::TryRecvError::Disconnected) => done.push((k, None)),
                Err(mpsc::TryRecvError::Empty) => {}
            }
        }
        for (k, r) in done.into_iter().rev() {
            let job = self.jobs.remove(k);
            match r {
                Some(JobResult::Propagated(Ok(steps), summaries)) => {
                    for (f, s) in summaries {
                        if f < self.frames.len() {
                            self.frames[f] = s;
                        }
                    }
                    self.refresh_stats();
                    let added: usize = steps.iter().map(|s| s.added).sum();
                    let last = steps.last().map_or(self.frame, |s| s.frame);
                    self.message = format!(
                        "propagated: {added} instance(s) added over frames {}..={last} (source: propagated, pending; accept with Y)",
                        self.frame + 1
                    );
                }
                Some(JobResult::Propagated(Err(e), _)) => self.error = Some(format!("propagation failed: {e}")),
                Some(JobResult::Exported(Ok(s))) => self.message = s.lines().next().unwrap_or("exported").to_string(),
                Some(JobResult::Exported(Err(e))) => self.error = Some(format!("export failed: {e}")),
                Some(JobResult::PreLabelled { frame, predictions, labeler, took }) => {
                    self.prelabeler = Some(labeler);
                    match predictions.and_then(|p| self.apply_predictions(frame, p, took)) {
                        Ok(()) => {}
                        Err(e) => self.error = Some(format!("pre-labelling failed: {e}")),
                    }
                }
                None => self.error = Some(format!("{} stopped unexpectedly", job.label)),
            }
        }
    }
}
