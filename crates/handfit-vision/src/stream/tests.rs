use std::io::{Cursor, Read};

use image::{ImageBuffer, ImageFormat, Luma};

use super::*;

/// A gray PNG of `w` × `h` px with a pattern that depends on `seed`.
fn png(w: u32, h: u32, seed: u32) -> Vec<u8> {
    let img: ImageBuffer<Luma<u8>, Vec<u8>> =
        ImageBuffer::from_fn(w, h, |i, j| Luma([((i * 7 + j * 3 + seed) % 251) as u8]));
    let mut out = Cursor::new(Vec::new());
    img.write_to(&mut out, ImageFormat::Png).expect("encoding a test image");
    out.into_inner()
}

/// Every frame of `bytes` (its bytes and offset), or the first error.
fn split(bytes: &[u8]) -> (Vec<(u64, Vec<u8>)>, Option<VisionError>) {
    let mut stream = PngStream::new(bytes, "<test>");
    let mut frames = Vec::new();
    loop {
        match stream.next_frame() {
            Ok(Some(f)) => frames.push((f.offset, f.bytes.to_vec())),
            Ok(None) => return (frames, None),
            Err(e) => return (frames, Some(e)),
        }
    }
}

#[test]
fn concatenated_pngs_split_into_the_same_images() {
    let images = [png(16, 16, 0), png(40, 24, 1), png(17, 33, 2)];
    let bytes = images.concat();
    let (frames, err) = split(&bytes);
    assert!(err.is_none(), "{err:?}");
    assert_eq!(frames.len(), 3);
    let mut offset = 0u64;
    for ((at, got), want) in frames.iter().zip(&images) {
        assert_eq!(*at, offset);
        assert_eq!(got, want);
        offset += want.len() as u64;
    }
    let mut stream = PngStream::new(&bytes[..], "<test>");
    let f = stream.next_frame().unwrap().unwrap();
    assert_eq!(f.origin, "<test> frame 0 (byte 0)");
    assert_eq!((f.width, f.height), (16, 16));
    assert_eq!((f.decode().unwrap().width(), f.decode().unwrap().height()), (16, 16));
}

#[test]
fn an_empty_stream_has_no_frames() {
    let (frames, err) = split(&[]);
    assert!(frames.is_empty() && err.is_none());
}

#[test]
fn a_stream_cut_anywhere_in_a_frame_is_truncated_with_its_index_and_offset() {
    let (a, b) = (png(16, 16, 0), png(20, 16, 1));
    for cut in 1..b.len() {
        let bytes = [&a[..], &b[..cut]].concat();
        let (frames, err) = split(&bytes);
        assert_eq!(frames.len(), 1, "cut {cut}");
        match err {
            Some(VisionError::StreamTruncated { frame: 1, offset, len, .. }) => {
                assert_eq!((offset, len), (a.len() as u64, cut), "cut {cut}");
            }
            other => panic!("cut {cut}: {other:?}"),
        }
    }
}

#[test]
fn bytes_that_are_not_a_png_name_the_frame() {
    let bytes = [&png(16, 16, 0)[..], b"\xff\xd8\xff\xe0 a JPEG"].concat();
    let (frames, err) = split(&bytes);
    assert_eq!(frames.len(), 1);
    match err {
        Some(VisionError::NotPng { origin, kind: Some("JPEG"), .. }) => {
            assert!(origin.contains("frame 1") && origin.contains("byte"), "{origin}");
        }
        other => panic!("{other:?}"),
    }
}

#[test]
fn header_limits_hold_before_the_rest_of_the_frame_is_read() {
    let mut big = png(16, 16, 0);
    big[16..20].copy_from_slice(&100_000u32.to_be_bytes());
    let (_, err) = split(&big);
    assert!(matches!(err, Some(VisionError::TooLarge { width: 100_000, .. })), "{err:?}");
    let mut small = png(16, 16, 0);
    small[20..24].copy_from_slice(&3u32.to_be_bytes());
    assert!(matches!(split(&small).1, Some(VisionError::TooSmall { height: 3, .. })));
    let mut not_ihdr = png(16, 16, 0);
    not_ihdr[12..16].copy_from_slice(b"IDAT");
    assert!(matches!(split(&not_ihdr).1, Some(VisionError::Corrupt { .. })));
}

#[test]
fn a_chunk_length_that_lies_costs_no_memory() {
    let mut bytes = png(16, 16, 0);
    // The IDAT chunk follows IHDR (8 + 25 bytes): claim 200 MiB, then end the stream.
    bytes[33..37].copy_from_slice(&(200u32 << 20).to_be_bytes());
    let mut stream = PngStream::new(&bytes[..], "<test>");
    assert!(matches!(stream.next_frame(), Err(VisionError::StreamTruncated { frame: 0, .. })));
    assert!(stream.buffer.capacity() <= 2 * MAX_READ_RESERVE, "{}", stream.buffer.capacity());
    assert!(stream.next_frame().unwrap().is_none(), "the stream is finished after an error");
    bytes[33..37].copy_from_slice(&MAX_CHUNK_LENGTH.to_be_bytes());
    assert!(matches!(split(&bytes).1, Some(VisionError::StreamFrameTooLarge { .. })));
    bytes[33..37].copy_from_slice(&(MAX_CHUNK_LENGTH + 1).to_be_bytes());
    assert!(matches!(split(&bytes).1, Some(VisionError::Corrupt { .. })));
}

/// A long stream made on the fly (one PNG repeated `left` times), counting what is read.
struct Repeating {
    frame: Vec<u8>,
    at: usize,
    left: usize,
    consumed: std::rc::Rc<std::cell::Cell<u64>>,
}

impl Read for Repeating {
    fn read(&mut self, out: &mut [u8]) -> std::io::Result<usize> {
        if self.left == 0 {
            return Ok(0);
        }
        let n = out.len().min(self.frame.len() - self.at);
        out[..n].copy_from_slice(&self.frame[self.at..self.at + n]);
        self.at += n;
        if self.at == self.frame.len() {
            self.at = 0;
            self.left -= 1;
        }
        self.consumed.set(self.consumed.get() + n as u64);
        Ok(n)
    }
}

#[test]
fn a_long_stream_is_read_one_frame_at_a_time_in_flat_memory() {
    let frame = png(64, 48, 5);
    let consumed = std::rc::Rc::new(std::cell::Cell::new(0));
    let frames = 2000;
    let reader = Repeating { frame: frame.clone(), at: 0, left: frames, consumed: consumed.clone() };
    let mut stream = PngStream::new(reader, "<test>");
    let mut capacity_after_first = None;
    let mut count = 0;
    while let Some(f) = stream.next_frame().unwrap() {
        assert_eq!(f.bytes, &frame[..]);
        count += 1;
        // Nothing of the next frame has been read: the reader is exactly at this frame's end.
        assert_eq!(consumed.get(), count as u64 * frame.len() as u64);
        let capacity = stream.buffer.capacity();
        assert!(capacity < 2 * frame.len() + CHUNK_HEAD_LEN, "capacity {capacity} for a {}-byte frame", frame.len());
        assert_eq!(*capacity_after_first.get_or_insert(capacity), capacity, "frame {count}");
    }
    assert_eq!(count, frames);
    assert_eq!(stream.bytes_read(), (frames * frame.len()) as u64);
}
