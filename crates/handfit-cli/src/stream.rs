//! `handfit track -`: frames from a PNG stream on standard input, each tracked as it
//! arrives and its record flushed.
//!
//! A reader thread splits the stream into frames ([`PngStream`]) and hands them over one at
//! a time, so that waiting for the next frame can notice a signal: a live stream (a camera
//! through ffmpeg) may send nothing for a while, and a blocked read would not return. The
//! first SIGINT or SIGTERM ends the input: the frame being read is dropped, the frames
//! tracked so far keep their records (the outputs are committed), and the run exits with
//! 128 + the signal's number ([`StreamStopped`]). A stream that ends inside a frame keeps
//! the same ([`StreamCut`], exit status 3).

use std::sync::mpsc::{self, Receiver, RecvTimeoutError, Sender, SyncSender};
use std::time::Duration;

use anyhow::{anyhow, Result};
use handfit::core::constraints::ConstraintSet;
use handfit::core::model::HandModel;
use handfit::vision::pipeline::{PipelineConfig, PngInput};
use handfit::vision::stream::{PngStream, StreamFrame};
use handfit::vision::VisionError;
use indicatif::ProgressBar;

use super::interrupt::{self, Interrupted};
use super::track::{new_stage, overlay_name, FrameLoop, LoopSummary, Outputs, TrackArgs, STDIN_NAME};

/// How often waiting for the next frame looks for a signal: short against a frame's
/// tracking time (milliseconds to a second), long against the cost of a look.
const SIGNAL_POLL: Duration = Duration::from_millis(50);

/// `handfit track -`: the stream ended inside a frame. The records of the whole frames
/// before it were written (the output committed); the command exits with
/// [`StreamCut::EXIT_STATUS`].
#[derive(Debug)]
pub struct StreamCut {
    /// The stream's message: the frame's index, its byte offset, the bytes that arrived.
    pub message: String,
    /// Whole frames tracked and written.
    pub frames: usize,
    /// Where the records went.
    pub out: String,
}

impl StreamCut {
    /// The exit status of a run whose input stream was cut (3; 1 is a failure with nothing
    /// written, 2 a usage error).
    pub const EXIT_STATUS: u8 = 3;
}

impl std::fmt::Display for StreamCut {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "{}; the track of the {} whole frames before it is written to {}",
            self.message, self.frames, self.out
        )
    }
}

impl std::error::Error for StreamCut {}

/// `handfit track -`: a signal ended the stream. The records of the frames tracked before
/// it were written (the output committed); the command exits with the signal's
/// [`Interrupted::exit_status`].
#[derive(Debug)]
pub struct StreamStopped {
    /// The signal.
    pub stop: Interrupted,
    /// Frames tracked and written.
    pub frames: usize,
    /// Where the records went.
    pub out: String,
}

impl std::fmt::Display for StreamStopped {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "interrupted by {}: the stream stopped; the {} frames tracked before it are kept in {}",
            self.stop.signal_name(),
            self.frames,
            self.out
        )
    }
}

impl std::error::Error for StreamStopped {}

/// A frame handed over by the reader thread: [`StreamFrame`]'s fields, owned.
struct OwnedFrame {
    index: usize,
    offset: u64,
    origin: String,
    width: u32,
    height: u32,
    bytes: Vec<u8>,
}

impl OwnedFrame {
    fn view(&self) -> StreamFrame<'_> {
        StreamFrame {
            index: self.index,
            offset: self.offset,
            origin: &self.origin,
            width: self.width,
            height: self.height,
            bytes: &self.bytes,
        }
    }
}

/// What the reader thread sends: the next frame, `None` at the end, or the stream's error.
type NextFrame = std::result::Result<Option<OwnedFrame>, VisionError>;

/// The frames of standard input, read by a thread of their own. At most one frame waits
/// while one is tracked; frame buffers go back to the reader to be reused.
struct StdinFrames {
    frames: Receiver<NextFrame>,
    spare: Sender<Vec<u8>>,
}

impl StdinFrames {
    fn spawn() -> Self {
        let (send, frames): (SyncSender<NextFrame>, _) = mpsc::sync_channel(0);
        let (spare, spares) = mpsc::channel::<Vec<u8>>();
        std::thread::spawn(move || {
            let mut stream = PngStream::new(std::io::stdin().lock(), STDIN_NAME);
            loop {
                let next = stream.next_frame().map(|frame| {
                    frame.map(|f| {
                        let mut bytes = spares.try_recv().unwrap_or_default();
                        bytes.clear();
                        bytes.extend_from_slice(f.bytes);
                        let origin = f.origin.to_string();
                        OwnedFrame { index: f.index, offset: f.offset, origin, width: f.width, height: f.height, bytes }
                    })
                });
                let more = matches!(next, Ok(Some(_)));
                // The tracking side has gone (it stopped): nothing more to read for.
                if send.send(next).is_err() || !more {
                    break;
                }
            }
        });
        StdinFrames { frames, spare }
    }

    /// The next frame, waiting for it; `Err` once a signal has been received.
    fn next(&self) -> std::result::Result<NextFrame, Interrupted> {
        loop {
            interrupt::check()?;
            match self.frames.recv_timeout(SIGNAL_POLL) {
                Ok(next) => return Ok(next),
                Err(RecvTimeoutError::Timeout) => {}
                // The reader always sends its last message before it ends.
                Err(RecvTimeoutError::Disconnected) => return Ok(Ok(None)),
            }
        }
    }

    /// Gives a frame's buffer back to the reader.
    fn recycle(&self, frame: OwnedFrame) {
        // A reader that has ended needs no buffer.
        let _ = self.spare.send(frame.bytes);
    }
}

/// How the stream ended.
enum End {
    /// After a whole frame.
    Finished,
    /// Inside a frame.
    Cut(VisionError),
    /// By a signal.
    Signal(Interrupted),
}

/// `handfit track -`: frames from a PNG stream on standard input, each tracked as it
/// arrives, every record flushed (module docs). A stream cut inside a frame keeps (commits)
/// the track of the whole frames and returns [`StreamCut`]; a signal keeps the track so far
/// and returns [`StreamStopped`].
pub fn track_stream(
    args: &TrackArgs,
    model: &HandModel,
    cons: &ConstraintSet,
    config: PipelineConfig,
    outputs: Outputs,
) -> Result<LoopSummary> {
    let stream = StdinFrames::spawn();
    // `--background-frames N` without a background file: the first N frames are held (their
    // bytes, with their names) until the background is made of them, then tracked.
    let needed = if config.mask.background.path.is_some() { 0 } else { config.mask.background.frames };
    let mut held: Vec<(String, Vec<u8>)> = Vec::new();
    let mut outputs = Some((outputs, config));
    let mut lp: Option<FrameLoop<'_>> = None;
    let mut first: Option<(String, u32, u32)> = None;
    let end = loop {
        let frame = match stream.next() {
            Err(stop) => break End::Signal(stop),
            Ok(Ok(Some(f))) => f,
            Ok(Ok(None)) => break End::Finished,
            Ok(Err(e @ VisionError::StreamTruncated { .. })) => break End::Cut(e),
            Ok(Err(e)) => return Err(e.into()),
        };
        match &first {
            None => first = Some((frame.origin.clone(), frame.width, frame.height)),
            Some((origin, w, h)) if (frame.width, frame.height) != (*w, *h) => {
                return Err(VisionError::FrameSizeMismatch {
                    origin: frame.origin.clone(),
                    width: frame.width,
                    height: frame.height,
                    first: origin.clone(),
                    first_width: *w,
                    first_height: *h,
                }
                .into());
            }
            Some(_) => {}
        }
        let tracked = (|| -> Result<()> {
            if lp.is_none() && held.len() < needed {
                held.push((frame.origin.clone(), frame.bytes.clone()));
                if held.len() < needed {
                    return Ok(());
                }
            }
            if let Some((outputs, config)) = outputs.take() {
                let size = (frame.width, frame.height);
                let mut stage = new_stage(args.setup.init.as_deref(), model, cons, config, size)?;
                if !held.is_empty() {
                    stage.prepare_background(held.iter().map(|(_, bytes)| PngInput::Bytes(bytes)))?;
                }
                let mut l = FrameLoop::new(model, stage, size, outputs, ProgressBar::hidden()).flushing_each_record();
                for (k, (label, bytes)) in held.iter().enumerate() {
                    l.push(PngInput::Bytes(bytes), label, &overlay_name(None, k))?;
                }
                let current_was_held = !held.is_empty();
                held = Vec::new();
                lp = Some(l);
                if current_was_held {
                    return Ok(());
                }
            }
            if let Some(l) = lp.as_mut() {
                l.push(frame.view().into(), &frame.origin, &overlay_name(None, frame.index))?;
            }
            Ok(())
        })();
        match tracked {
            Ok(()) => stream.recycle(frame),
            // A signal during the frame: it is dropped, the track so far kept.
            Err(e) => match e.downcast::<Interrupted>() {
                Ok(stop) => break End::Signal(stop),
                Err(e) => return Err(e),
            },
        }
    };
    let Some(lp) = lp else {
        return Err(match end {
            End::Signal(stop) => stop.into(),
            _ if !held.is_empty() => anyhow!(
                "{STDIN_NAME}: the stream ended after {} whole frames, but --background-frames asks for {needed}; nothing written",
                held.len()
            ),
            End::Cut(e) => anyhow!("{e}; no whole frame arrived, nothing written"),
            End::Finished => anyhow!("{STDIN_NAME}: no frames (the stream is empty); nothing written"),
        });
    };
    if matches!(end, End::Signal(_)) {
        interrupt::keep_outputs();
    }
    let done = lp.finish()?;
    match end {
        End::Finished => Ok(done),
        End::Cut(e) => {
            eprintln!("{}", done.report());
            Err(StreamCut { message: e.to_string(), frames: done.frames, out: done.out }.into())
        }
        End::Signal(stop) => {
            eprintln!("{}", done.report());
            Err(StreamStopped { stop, frames: done.frames, out: done.out }.into())
        }
    }
}
