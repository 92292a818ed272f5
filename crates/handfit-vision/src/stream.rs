//! A stream of concatenated PNG images, split into frames as they arrive.
//!
//! `ffmpeg -i video.mp4 -f image2pipe -vcodec png -` writes one PNG after another with
//! nothing between them. [`PngStream`] finds each image's end by walking its chunks — the
//! 8-byte signature, then `length`, `type`, `data`, `CRC` chunks up to `IEND` — and hands out
//! that one image's bytes; decoding them (and checking the CRCs and the compressed data)
//! stays with the PNG decoder ([`StreamFrame::decode`], [`Pipeline::step_png`]).
//!
//! Memory stays flat: the stream holds one frame's bytes at a time, in one buffer reused
//! from frame to frame, and reads exactly up to the frame's last byte (nothing of the next
//! frame is read before it is asked for), so a live source is consumed frame by frame. A
//! frame is held to the limits of a PNG file: at most [`MAX_FILE_BYTES`] bytes, and the
//! header's size within [`MIN_WIDTH`](crate::MIN_WIDTH)..=[`MAX_WIDTH`](crate::MAX_WIDTH) ×
//! [`MIN_HEIGHT`](crate::MIN_HEIGHT)..=[`MAX_HEIGHT`](crate::MAX_HEIGHT), checked as soon as
//! its IHDR chunk has arrived.
//!
//! [`Pipeline::step_png`]: crate::pipeline::Pipeline::step_png
//! [`MAX_WIDTH`]: crate::MAX_WIDTH
//! [`MAX_HEIGHT`]: crate::MAX_HEIGHT
//!
//! ```
//! use handfit_vision::stream::PngStream;
//! # fn png(w: u32) -> Vec<u8> {
//! #     let img = image::GrayImage::from_pixel(w, 16, image::Luma([9u8]));
//! #     let mut out = std::io::Cursor::new(Vec::new());
//! #     img.write_to(&mut out, image::ImageFormat::Png).unwrap();
//! #     out.into_inner()
//! # }
//! let bytes = [png(16), png(20)].concat();
//! let mut stream = PngStream::new(&bytes[..], "<stdin>");
//! let mut widths = Vec::new();
//! while let Some(frame) = stream.next_frame()? {
//!     widths.push(frame.decode()?.width());
//! }
//! assert_eq!(widths, [16, 20]);
//! # Ok::<(), handfit_vision::VisionError>(())
//! ```

use std::io::Read;
use std::path::PathBuf;

use crate::error::{Result, VisionError};
use crate::load::{check_size, decode_png_from, header_size, DecodedImage, MAX_FILE_BYTES, PNG_SIGNATURE};

/// Largest chunk length the PNG specification allows (2³¹ − 1 bytes).
pub const MAX_CHUNK_LENGTH: u32 = 0x7fff_ffff;

/// Length of the PNG signature, bytes.
const SIGNATURE_LEN: usize = 8;
/// A chunk's length and type fields, bytes.
const CHUNK_HEAD_LEN: usize = 8;
/// A chunk's CRC field, bytes.
const CHUNK_CRC_LEN: usize = 4;
/// The length of an IHDR chunk's data, bytes.
const IHDR_LEN: u32 = 13;

/// One frame of a [`PngStream`]: its bytes, borrowed until the next frame is read.
#[derive(Debug, Clone, Copy)]
pub struct StreamFrame<'a> {
    /// The frame's index in the stream (0-based).
    pub index: usize,
    /// Byte offset of the frame's first byte in the stream.
    pub offset: u64,
    /// The frame's name in messages: the stream's name, the index and the offset
    /// (`<stdin> frame 3 (byte 7128)`).
    pub origin: &'a str,
    /// Width from the frame's header, px.
    pub width: u32,
    /// Height from the frame's header, px.
    pub height: u32,
    /// The whole PNG, signature to IEND chunk.
    pub bytes: &'a [u8],
}

impl StreamFrame<'_> {
    /// Decodes the frame, as [`decode_png`](crate::decode_png) does, with errors naming the
    /// frame ([`StreamFrame::origin`]).
    ///
    /// # Errors
    /// Those of [`decode_png`](crate::decode_png).
    pub fn decode(&self) -> Result<DecodedImage> {
        decode_png_from(self.bytes, self.origin.to_string())
    }
}

/// Splits a byte stream of concatenated PNGs into frames (see the module's documentation).
///
/// After an error the stream is finished: the error's frame and everything after it are
/// not read, and [`PngStream::next_frame`] returns `Ok(None)`.
#[derive(Debug)]
pub struct PngStream<R> {
    reader: R,
    name: String,
    buffer: Vec<u8>,
    origin: String,
    size: (u32, u32),
    frames: usize,
    offset: u64,
    finished: bool,
}

impl<R: Read> PngStream<R> {
    /// A stream over `reader`, named `name` in messages (`<stdin>`). `reader` is read with
    /// exact-length reads; give a buffered reader (a locked standard input is one) for a
    /// source where each read is a system call.
    pub fn new(reader: R, name: impl Into<String>) -> Self {
        Self {
            reader,
            name: name.into(),
            buffer: Vec::new(),
            origin: String::new(),
            size: (0, 0),
            frames: 0,
            offset: 0,
            finished: false,
        }
    }

    /// Whole frames read so far.
    pub fn frames_read(&self) -> usize {
        self.frames
    }

    /// Bytes of whole frames read so far (the offset of the next frame).
    pub fn bytes_read(&self) -> u64 {
        self.offset
    }

    /// The next frame, or `None` at the end of the stream (it ends after a whole frame, or
    /// is empty) and after an error.
    ///
    /// # Errors
    /// - [`VisionError::StreamTruncated`]: the stream ends inside a frame (inside its
    ///   signature or one of its chunks), with the frame's index, offset and the bytes that
    ///   arrived;
    /// - [`VisionError::NotPng`]: a frame does not start with the PNG signature (with what
    ///   it looks like instead);
    /// - [`VisionError::Corrupt`]: the first chunk is not a 13-byte IHDR, or a chunk length
    ///   exceeds [`MAX_CHUNK_LENGTH`];
    /// - [`VisionError::TooLarge`], [`VisionError::TooSmall`]: the header's size is outside
    ///   the limits of a PNG file;
    /// - [`VisionError::StreamFrameTooLarge`]: the frame exceeds [`MAX_FILE_BYTES`];
    /// - [`VisionError::Io`]: the reader failed.
    ///
    /// Errors other than `Io` name the frame (stream name, index, byte offset).
    pub fn next_frame(&mut self) -> Result<Option<StreamFrame<'_>>> {
        if self.finished {
            return Ok(None);
        }
        match self.read_frame() {
            Ok(true) => {
                let frame = StreamFrame {
                    index: self.frames,
                    offset: self.offset,
                    origin: &self.origin,
                    width: self.size.0,
                    height: self.size.1,
                    bytes: &self.buffer,
                };
                self.frames += 1;
                self.offset += self.buffer.len() as u64;
                Ok(Some(frame))
            }
            Ok(false) => {
                self.finished = true;
                Ok(None)
            }
            Err(e) => {
                self.finished = true;
                Err(e)
            }
        }
    }

    /// Reads the next frame into `buffer`; `false` at a clean end of the stream.
    fn read_frame(&mut self) -> Result<bool> {
        self.buffer.clear();
        self.origin = format!("{} frame {} (byte {})", self.name, self.frames, self.offset);
        if self.fill(SIGNATURE_LEN)? == 0 {
            return Ok(false);
        }
        if self.buffer[..] != PNG_SIGNATURE[..self.buffer.len()] {
            // The header check says what the bytes look like instead.
            header_size(&self.buffer, &self.origin)?;
        }
        if self.buffer.len() < SIGNATURE_LEN {
            return Err(self.truncated("inside the PNG signature".into()));
        }
        let mut first = true;
        loop {
            let head_at = self.buffer.len();
            if self.fill(CHUNK_HEAD_LEN)? < CHUNK_HEAD_LEN {
                return Err(self.truncated("inside a chunk header".into()));
            }
            let head = &self.buffer[head_at..];
            let length = u32::from_be_bytes([head[0], head[1], head[2], head[3]]);
            let kind = [head[4], head[5], head[6], head[7]];
            let kind_name = String::from_utf8_lossy(&kind).into_owned();
            if length > MAX_CHUNK_LENGTH {
                return Err(self.corrupt(format!("chunk {kind_name:?} claims {length} bytes, above 2^31 - 1")));
            }
            if first && (&kind != b"IHDR" || length != IHDR_LEN) {
                return Err(self.corrupt(format!("first chunk is {kind_name:?} of {length} bytes, not a 13-byte IHDR")));
            }
            let rest = length as usize + CHUNK_CRC_LEN;
            if (self.buffer.len() + rest) as u64 > MAX_FILE_BYTES {
                return Err(VisionError::StreamFrameTooLarge { origin: self.origin.clone(), limit: MAX_FILE_BYTES });
            }
            if self.fill(rest)? < rest {
                return Err(self.truncated(format!("inside its {kind_name:?} chunk of {length} bytes")));
            }
            if first {
                let (width, height) = header_size(&self.buffer, &self.origin)?;
                check_size(&self.origin, width, height)?;
                self.size = (width, height);
                first = false;
            }
            if &kind == b"IEND" {
                return Ok(true);
            }
        }
    }

    /// Appends up to `n` bytes from the reader to `buffer` (fewer only at the end of the
    /// stream); returns how many arrived.
    fn fill(&mut self, n: usize) -> Result<usize> {
        let before = self.buffer.len();
        self.buffer.try_reserve(n.min(MAX_READ_RESERVE)).map_err(|e| self.io(std::io::Error::other(e)))?;
        let got = (&mut self.reader).take(n as u64).read_to_end(&mut self.buffer);
        got.map_err(|e| self.io(e))?;
        Ok(self.buffer.len() - before)
    }

    fn truncated(&self, message: String) -> VisionError {
        VisionError::StreamTruncated {
            origin: self.name.clone(),
            frame: self.frames,
            offset: self.offset,
            len: self.buffer.len(),
            message,
        }
    }

    fn corrupt(&self, message: String) -> VisionError {
        VisionError::Corrupt { origin: self.origin.clone(), message }
    }

    fn io(&self, source: std::io::Error) -> VisionError {
        VisionError::Io { path: PathBuf::from(&self.origin), source }
    }
}

/// Most bytes reserved ahead of a read (1 MiB): a chunk that claims more grows the buffer
/// as its bytes arrive, so a length field that lies costs no memory.
const MAX_READ_RESERVE: usize = 1 << 20;

#[cfg(test)]
mod tests;
