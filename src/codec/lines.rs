//! A sans-IO line splitter over one fixed block buffer, shared by the text decoders
//! ([`super::csv`], [`super::candump`]).
//!
//! The caller writes input into [`LineBuffer::space`] and reports it with
//! [`LineBuffer::commit`] (or copies it in with [`LineBuffer::push`]), says
//! [`LineBuffer::finish`] at the end of the input, and takes lines with
//! [`LineBuffer::next_line`]: `\n`-terminated lines are found in place with `memchr` (nothing is
//! allocated per line); the line's bytes stay valid until the next call that takes `&mut self`.
//!
//! * A line is its bytes without the `\n` (a `\r` before it is kept: the decoders decide).
//! * A last line without a `\n` is a line with `terminated = false`.
//! * A line that does not fit the buffer with its `\n` (content ≥ capacity bytes) is one
//!   [`LineStep::TooLong`]; its bytes up to and including the next `\n` are dropped, and the
//!   line after it keeps its right number.
//! * Every byte is accounted for: at the end, [`LineBuffer::bytes_in`] =
//!   Σ [`Line::consumed`] + [`LineBuffer::bytes_dropped`].

/// One line, as a byte range of the buffer.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Line {
    /// 1-based line number.
    pub number: u64,
    /// Byte offset of the line's first byte in the input.
    pub offset: u64,
    /// Ended by `\n` (false for a last line cut short).
    pub terminated: bool,
    start: usize,
    end: usize,
}

impl Line {
    /// Input bytes the line took, its `\n` included.
    #[inline]
    pub fn consumed(&self) -> u64 {
        (self.end - self.start) as u64 + u64::from(self.terminated)
    }
}

/// What [`LineBuffer::next_line`] found.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LineStep {
    Line(Line),
    /// A line longer than the buffer: reported once, its bytes dropped.
    TooLong {
        /// 1-based line number.
        number: u64,
        /// Byte offset of the line's first byte in the input.
        offset: u64,
    },
    /// No complete line buffered: write more input (or [`LineBuffer::finish`]).
    NeedData,
    /// All input is consumed.
    End,
}

/// Block-buffered line splitter; see the module docs.
#[derive(Debug)]
pub struct LineBuffer {
    buf: Vec<u8>,
    start: usize,
    end: usize,
    eof: bool,
    line: u64,
    /// Dropping the rest of an over-long line.
    skipping: bool,
    /// Input offset of `buf[start]`.
    offset: u64,
    bytes_in: u64,
    dropped: u64,
}

impl LineBuffer {
    /// A splitter whose buffer holds `capacity` bytes (also the limit of a line with its `\n`).
    pub fn new(capacity: usize) -> Self {
        LineBuffer {
            buf: vec![0; capacity.max(1)],
            start: 0,
            end: 0,
            eof: false,
            line: 0,
            skipping: false,
            offset: 0,
            bytes_in: 0,
            dropped: 0,
        }
    }

    /// Lines taken so far (the number of the last one).
    pub fn lines(&self) -> u64 {
        self.line
    }

    /// Input bytes written so far.
    pub fn bytes_in(&self) -> u64 {
        self.bytes_in
    }

    /// Input bytes of over-long lines, dropped.
    pub fn bytes_dropped(&self) -> u64 {
        self.dropped
    }

    /// Has [`LineBuffer::finish`] been called?
    pub fn is_finished(&self) -> bool {
        self.eof
    }

    /// The bytes of `line` (valid until the next `&mut self` call).
    #[inline]
    pub fn bytes(&self, line: &Line) -> &[u8] {
        &self.buf[line.start..line.end]
    }

    /// Free room to write input into (moves the buffered partial line to the front first).
    /// Empty only when [`LineBuffer::next_line`] has not been asked since the buffer filled.
    pub fn space(&mut self) -> &mut [u8] {
        if self.start > 0 {
            self.buf.copy_within(self.start..self.end, 0);
            self.end -= self.start;
            self.start = 0;
        }
        &mut self.buf[self.end..]
    }

    /// `n` bytes were written to the front of [`LineBuffer::space`].
    pub fn commit(&mut self, n: usize) {
        assert!(self.end + n <= self.buf.len(), "commit past the buffer");
        self.end += n;
        self.bytes_in += n as u64;
    }

    /// Copies as much of `data` as fits; returns the number of bytes taken.
    pub fn push(&mut self, data: &[u8]) -> usize {
        let space = self.space();
        let n = space.len().min(data.len());
        space[..n].copy_from_slice(&data[..n]);
        self.commit(n);
        n
    }

    /// The input has ended.
    pub fn finish(&mut self) {
        self.eof = true;
    }

    /// Drop `n` bytes at the front of the buffered input.
    #[inline]
    fn advance(&mut self, n: usize) {
        self.start += n;
        self.offset += n as u64;
    }

    /// The next line, an over-long line, or what is needed to go on.
    #[inline]
    pub fn next_line(&mut self) -> LineStep {
        loop {
            let window = &self.buf[self.start..self.end];
            if let Some(i) = memchr::memchr(b'\n', window) {
                let start = self.start;
                let offset = self.offset;
                self.advance(i + 1);
                if self.skipping {
                    self.skipping = false;
                    self.dropped += i as u64 + 1;
                    continue;
                }
                self.line += 1;
                return LineStep::Line(Line {
                    number: self.line,
                    offset,
                    terminated: true,
                    start,
                    end: start + i,
                });
            }
            if self.skipping {
                self.dropped += window.len() as u64;
                self.start = 0;
                self.end = 0;
                self.offset += window.len() as u64;
                return if self.eof {
                    LineStep::End
                } else {
                    LineStep::NeedData
                };
            }
            if self.eof {
                if self.start == self.end {
                    return LineStep::End;
                }
                let (start, end, offset) = (self.start, self.end, self.offset);
                self.advance(end - start);
                self.line += 1;
                return LineStep::Line(Line {
                    number: self.line,
                    offset,
                    terminated: false,
                    start,
                    end,
                });
            }
            if self.start == 0 && self.end == self.buf.len() {
                // A whole buffer without a line end: report it, drop the rest of the line.
                let offset = self.offset;
                self.dropped += self.end as u64;
                self.offset += self.end as u64;
                self.start = 0;
                self.end = 0;
                self.skipping = true;
                self.line += 1;
                return LineStep::TooLong {
                    number: self.line,
                    offset,
                };
            }
            return LineStep::NeedData;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Feed `input` in pieces of `chunk` bytes; collect (number, offset, bytes, terminated) or
    /// `TooLong(number, offset)`.
    fn split(input: &[u8], capacity: usize, chunk: usize) -> (Vec<String>, LineBuffer) {
        let mut lb = LineBuffer::new(capacity);
        let mut fed = 0;
        let mut out = Vec::new();
        let mut consumed = 0;
        loop {
            match lb.next_line() {
                LineStep::Line(l) => {
                    consumed += l.consumed();
                    out.push(format!(
                        "{} {} {:?} {}",
                        l.number,
                        l.offset,
                        String::from_utf8_lossy(lb.bytes(&l)),
                        l.terminated
                    ))
                }
                LineStep::TooLong { number, offset } => out.push(format!("long {number} {offset}")),
                LineStep::NeedData => {
                    if fed == input.len() {
                        lb.finish();
                    } else {
                        let n = lb.push(&input[fed..(fed + chunk).min(input.len())]);
                        fed += n;
                    }
                }
                LineStep::End => break,
            }
        }
        assert_eq!(lb.bytes_in(), input.len() as u64);
        assert_eq!(consumed + lb.bytes_dropped(), lb.bytes_in());
        (out, lb)
    }

    #[test]
    fn lines_offsets_and_unterminated_last_line() {
        for chunk in [1, 2, 3, 7, 100] {
            let (out, _) = split(b"ab\n\ncd\r\nef", 8, chunk);
            assert_eq!(
                out,
                [
                    "1 0 \"ab\" true",
                    "2 3 \"\" true",
                    "3 4 \"cd\\r\" true",
                    "4 8 \"ef\" false"
                ],
                "chunk {chunk}"
            );
        }
    }

    #[test]
    fn over_long_lines_are_one_step_and_keep_numbers() {
        // capacity 4: "abc\n" fits (3 + line end), "abcd" does not.
        for chunk in [1, 3, 4] {
            let (out, lb) = split(b"abc\nabcdefghij\nx\nabcd", 4, chunk);
            assert_eq!(
                out,
                [
                    "1 0 \"abc\" true",
                    "long 2 4",
                    "3 15 \"x\" true",
                    "long 4 17"
                ],
                "chunk {chunk}"
            );
            assert_eq!(lb.bytes_dropped(), 11 + 4);
        }
        // An unterminated last line shorter than the buffer is a line.
        let (out, _) = split(b"abc", 4, 4);
        assert_eq!(out, ["1 0 \"abc\" false"]);
    }
}
