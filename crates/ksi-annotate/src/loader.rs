//! Image decoding off the UI thread, with neighbour prefetch.
//!
//! One worker thread takes requests (newest first, so the frame the user is looking at wins over
//! stale prefetches) and sends back decoded RGBA images; the UI thread only uploads textures.
//! Hand-written over `std::sync::mpsc`: the job is too small for a task runtime.

use std::collections::VecDeque;
use std::path::PathBuf;
use std::sync::{Arc, Condvar, Mutex, mpsc};

/// A decoded frame (or why it could not be decoded).
pub struct Decoded {
    /// Frame index.
    pub frame: usize,
    /// RGBA image or an error naming the file.
    pub image: Result<egui::ColorImage, String>,
}

struct Queue {
    jobs: VecDeque<(usize, PathBuf)>,
    stop: bool,
}

/// Background image decoder.
pub struct Loader {
    queue: Arc<(Mutex<Queue>, Condvar)>,
    rx: mpsc::Receiver<Decoded>,
    repaint: Arc<Mutex<Option<egui::Context>>>,
    worker: Option<std::thread::JoinHandle<()>>,
}

impl Loader {
    /// Starts the worker thread.
    pub fn new() -> Self {
        let queue = Arc::new((Mutex::new(Queue { jobs: VecDeque::new(), stop: false }), Condvar::new()));
        let repaint: Arc<Mutex<Option<egui::Context>>> = Arc::new(Mutex::new(None));
        let (tx, rx) = mpsc::channel();
        let (q, r) = (queue.clone(), repaint.clone());
        let worker = std::thread::Builder::new()
            .name("ksi-annotate-decode".into())
            .spawn(move || {
                loop {
                    let job = {
                        let (lock, cv) = &*q;
                        let mut g = lock.lock().unwrap_or_else(|e| e.into_inner());
                        while g.jobs.is_empty() && !g.stop {
                            g = cv.wait(g).unwrap_or_else(|e| e.into_inner());
                        }
                        if g.stop {
                            return;
                        }
                        g.jobs.pop_front()
                    };
                    let Some((frame, path)) = job else { continue };
                    let image = decode(&path);
                    if tx.send(Decoded { frame, image }).is_err() {
                        return;
                    }
                    if let Some(ctx) = r.lock().unwrap_or_else(|e| e.into_inner()).as_ref() {
                        ctx.request_repaint();
                    }
                }
            })
            .ok();
        Self { queue, rx, repaint, worker }
    }

    /// Lets the worker wake the UI when an image is ready.
    pub fn set_context(&self, ctx: &egui::Context) {
        let mut g = self.repaint.lock().unwrap_or_else(|e| e.into_inner());
        if g.is_none() {
            *g = Some(ctx.clone());
        }
    }

    /// Asks for `frame` (decoded before older requests); a pending request for it moves up.
    pub fn request(&self, frame: usize, path: PathBuf, urgent: bool) {
        let (lock, cv) = &*self.queue;
        let mut g = lock.lock().unwrap_or_else(|e| e.into_inner());
        g.jobs.retain(|(f, _)| *f != frame);
        if urgent {
            g.jobs.push_front((frame, path));
        } else {
            g.jobs.push_back((frame, path));
        }
        cv.notify_one();
    }

    /// Drops pending requests not in `keep`.
    pub fn retain(&self, keep: &[usize]) {
        let (lock, _) = &*self.queue;
        lock.lock().unwrap_or_else(|e| e.into_inner()).jobs.retain(|(f, _)| keep.contains(f));
    }

    /// Images decoded since the last call.
    pub fn poll(&self) -> Vec<Decoded> {
        self.rx.try_iter().collect()
    }
}

impl Default for Loader {
    fn default() -> Self {
        Self::new()
    }
}

impl Drop for Loader {
    fn drop(&mut self) {
        {
            let (lock, cv) = &*self.queue;
            lock.lock().unwrap_or_else(|e| e.into_inner()).stop = true;
            cv.notify_all();
        }
        if let Some(w) = self.worker.take() {
            let _ = w.join();
        }
    }
}

fn decode(path: &std::path::Path) -> Result<egui::ColorImage, String> {
    let img = image::open(path).map_err(|e| format!("{}: {e}", path.display()))?.to_rgba8();
    let size = [img.width() as usize, img.height() as usize];
    Ok(egui::ColorImage::from_rgba_unmultiplied(size, img.as_raw()))
}
