//! Chunk decoding: a chunk record's compressed records into a [`ChunkBuf`], through a
//! [`ChunkDecompressor`] that keeps the zstd and LZ4 contexts from chunk to chunk, with the
//! size and CRC checks. The LZ4 path calls liblz4's frame API on initialised memory only.

use mcap::records::ChunkHeader;
use mcap::{McapError, McapResult};

use super::framing::MAX_CHUNK;

/// An LZ4 frame decompression context (`LZ4F_dctx` of liblz4's frame API, through `lz4-sys`),
/// reused from chunk to chunk so that its block buffers are allocated once.
struct Lz4Dctx(lz4::liblz4::LZ4FDecompressionContext);

impl Lz4Dctx {
    fn new() -> std::io::Result<Self> {
        let mut ctx = lz4::liblz4::LZ4FDecompressionContext(std::ptr::null_mut());
        // SAFETY: FFI call with a valid out-pointer; the context is freed in `drop`.
        lz4::liblz4::check_error(unsafe {
            lz4::liblz4::LZ4F_createDecompressionContext(&mut ctx, lz4::liblz4::LZ4F_VERSION)
        })?;
        Ok(Lz4Dctx(ctx))
    }
}

impl Drop for Lz4Dctx {
    fn drop(&mut self) {
        // SAFETY: the context was created by `LZ4F_createDecompressionContext`, freed once.
        unsafe { lz4::liblz4::LZ4F_freeDecompressionContext(self.0) };
    }
}

impl std::fmt::Debug for Lz4Dctx {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("Lz4Dctx")
    }
}

/// The records of one chunk, decompressed: a byte buffer whose `bytes` are all initialised
/// (it only grows, zero-filled when it does), so that the LZ4 decoder writes into a `&mut [u8]`
/// and never into uninitialised memory, without zeroing 4 MiB again for every chunk. The
/// chunk is `bytes[..len]`.
#[derive(Debug, Default)]
pub(super) struct ChunkBuf {
    bytes: Vec<u8>,
    len: usize,
}

impl ChunkBuf {
    /// No chunk.
    #[inline]
    pub(super) fn clear(&mut self) {
        self.len = 0;
    }

    /// The chunk's bytes (read once per sample: no bounds check).
    #[inline(always)]
    pub(super) fn as_slice(&self) -> &[u8] {
        debug_assert!(self.len <= self.bytes.len());
        // SAFETY: `len <= bytes.len()` always: `clear` sets it to 0, `load` only to the length
        // of what it wrote into `bytes` (all of `bytes`, or at most the `initialised` part).
        unsafe { self.bytes.get_unchecked(..self.len) }
    }

    /// The first `n` bytes of the buffer as an initialised slice to decode into (grown,
    /// zero-filled, if it is shorter).
    fn initialised(&mut self, n: usize) -> &mut [u8] {
        if self.bytes.len() < n {
            self.bytes.resize(n, 0);
        }
        &mut self.bytes[..n]
    }
}

/// Decompresses chunks, keeping the zstd and LZ4 contexts from chunk to chunk (created on
/// first use).
#[derive(Default)]
pub(super) struct ChunkDecompressor {
    zstd: Option<zstd::bulk::Decompressor<'static>>,
    lz4: Lz4Decoder,
}

impl ChunkDecompressor {
    /// Decompress (or copy) a chunk's records into `out`, checking size and CRC.
    pub(super) fn load(
        &mut self,
        header: &ChunkHeader,
        data: &[u8],
        out: &mut ChunkBuf,
    ) -> McapResult<()> {
        let size = header.uncompressed_size;
        if size > MAX_CHUNK {
            return Err(McapError::ChunkTooLarge(size));
        }
        let size = size as usize;
        out.clear();
        match header.compression.as_str() {
            "" => {
                out.bytes.clear();
                out.bytes.extend_from_slice(data);
                out.len = out.bytes.len();
            }
            "zstd" => {
                if self.zstd.is_none() {
                    self.zstd = Some(zstd::bulk::Decompressor::new()?);
                }
                let d = self.zstd.as_mut().expect("just created");
                // The zstd crate's own safe API, into the Vec's spare capacity.
                out.bytes.clear();
                out.bytes.reserve(size);
                d.decompress_to_buffer(data, &mut out.bytes)
                    .map_err(|e| McapError::DecompressionError(e.to_string()))?;
                out.len = out.bytes.len();
            }
            "lz4" => {
                // One byte more than expected tells "longer than the chunk" from "exactly `size`".
                let n = self.lz4.decompress(data, size, out.initialised(size + 1))?;
                out.len = n;
            }
            other => return Err(McapError::UnsupportedCompression(other.to_string())),
        }
        if out.len != size {
            return Err(McapError::DecompressionError(format!(
                "chunk decompressed to {} bytes, header says {size}",
                out.len
            )));
        }
        if header.uncompressed_crc != 0 {
            let calculated = crc32fast::hash(out.as_slice());
            if calculated != header.uncompressed_crc {
                return Err(McapError::BadChunkCrc {
                    saved: header.uncompressed_crc,
                    calculated,
                });
            }
        }
        Ok(())
    }
}

/// liblz4's frame decoder with its context kept from frame to frame.
#[derive(Debug, Default)]
struct Lz4Decoder {
    /// Created on first use, dropped after an error (a context is only reusable after a frame
    /// it decoded completely).
    ctx: Option<Lz4Dctx>,
}

impl Lz4Decoder {
    /// Decode the one LZ4 frame (LZ4 frame format, `lz4_Frame_format.md`) that is a chunk's
    /// compressed data, expecting `size` bytes, into `dst` (initialised, `size + 1` bytes or
    /// more), through liblz4's frame API (`LZ4F_decompress`) straight into `dst` (no
    /// intermediate buffer); returns the bytes written. Bytes after the frame's end mark, a
    /// frame cut short and output beyond `size` are all errors: a chunk holds exactly one
    /// frame. A content or block checksum in the frame is verified; springride's writer leaves
    /// them out (the chunk CRC32 covers the same bytes), so its own files decode without the
    /// xxHash pass.
    fn decompress(&mut self, src: &[u8], size: usize, dst: &mut [u8]) -> McapResult<usize> {
        let lz4_err = |e: std::io::Error| McapError::DecompressionError(format!("lz4: {e}"));
        let incomplete = || {
            McapError::DecompressionError(format!(
                "lz4: frame incomplete or longer than the chunk's {size} bytes"
            ))
        };
        debug_assert!(dst.len() > size, "room for one byte more than the chunk");
        if self.ctx.is_none() {
            self.ctx = Some(Lz4Dctx::new().map_err(lz4_err)?);
        }
        let dctx = self.ctx.as_ref().expect("just created").0;
        let (mut src_pos, mut dst_pos) = (0usize, 0usize);
        let complete = loop {
            let (out, input) = (&mut dst[dst_pos..], &src[src_pos..]);
            let mut dst_size = out.len();
            let mut src_size = input.len();
            // SAFETY: `out` is an initialised, writable slice of `dst_size` bytes and `input`
            // a readable one of `src_size` bytes; liblz4 writes at most `dst_size` and reads
            // at most `src_size` bytes and reports the counts done.
            let r = unsafe {
                lz4::liblz4::LZ4F_decompress(
                    dctx,
                    out.as_mut_ptr(),
                    &mut dst_size,
                    input.as_ptr(),
                    &mut src_size,
                    std::ptr::null(),
                )
            };
            let r = match lz4::liblz4::check_error(r) {
                Ok(r) => r,
                Err(e) => {
                    self.ctx = None;
                    return Err(lz4_err(e));
                }
            };
            src_pos += src_size;
            dst_pos += dst_size;
            if r == 0 {
                break true;
            }
            if src_size == 0 && dst_size == 0 {
                break false;
            }
        };
        if !complete {
            self.ctx = None;
            return Err(incomplete());
        }
        if dst_pos > size || src_pos != src.len() {
            return Err(incomplete());
        }
        Ok(dst_pos)
    }
}

/// One frame decoded with a fresh context into `out` (the tests' entry point).
#[cfg(test)]
fn lz4_frame_decompress(src: &[u8], size: usize, out: &mut Vec<u8>) -> McapResult<()> {
    out.clear();
    out.resize(size + 1, 0);
    let n = Lz4Decoder::default().decompress(src, size, out)?;
    out.truncate(n);
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::recording::live_file::Lz4Checksums;

    /// One LZ4 frame of `data` at the default level, with both xxHash checksums or neither.
    fn lz4_frame(data: &[u8], checksum: bool) -> Vec<u8> {
        let checksums = Lz4Checksums {
            block: checksum,
            content: checksum,
        };
        crate::recording::live_file::lz4_frame(data, 0, checksums, Vec::new()).unwrap()
    }

    #[test]
    fn lz4_chunk_is_exactly_one_whole_frame() {
        // Linked blocks: 300 kB of varied bytes span several 64 KiB blocks.
        let data: Vec<u8> = (0..300_000u32)
            .map(|i| (i.wrapping_mul(2_654_435_761) >> 13) as u8 ^ (i / 7) as u8)
            .collect();
        let mut out = Vec::new();
        for checksum in [true, false] {
            let frame = lz4_frame(&data, checksum);
            lz4_frame_decompress(&frame, data.len(), &mut out).unwrap();
            assert!(out == data, "checksum {checksum}");
            let msg = |r: McapResult<()>| match r {
                Err(McapError::DecompressionError(m)) => m,
                other => panic!("{other:?}"),
            };
            // Cut short anywhere: an error, never a short chunk.
            for cut in [4, 7, 100, frame.len() / 2, frame.len() - 1] {
                let r = lz4_frame_decompress(&frame[..cut], data.len(), &mut out);
                let m = msg(r);
                assert!(m.starts_with("lz4: "), "cut {cut}: {m}");
            }
            // Bytes after the end mark.
            let mut longer = frame.clone();
            longer.extend_from_slice(&[0, 1, 2]);
            let r = lz4_frame_decompress(&longer, data.len(), &mut out);
            let m = msg(r);
            assert!(
                m.contains("frame incomplete or longer than the chunk"),
                "{m}"
            );
            // More output than the header's size.
            let r = lz4_frame_decompress(&frame, data.len() - 1, &mut out);
            let m = msg(r);
            assert!(m.contains("longer than the chunk's 299999 bytes"), "{m}");
        }
        // A flipped byte in the content is caught by the frame's content checksum.
        let mut bad = lz4_frame(&data, true);
        let n = bad.len();
        bad[n - 2] ^= 0x40;
        assert!(lz4_frame_decompress(&bad, data.len(), &mut out).is_err());
    }
}
