//! DBC file syntax: the text encoding, a tokenizer and the statements springride reads.
//!
//! Written here rather than taken from `can-dbc` because that crate (10.0) stores a standard
//! message ID as `u16` (an ID above 0x7FF without the extended flag is silently cut to 16
//! bits, so the signal would be bound to another frame) and only reads UTF-8. The grammar
//! follows cantools' DBC loader (the reference springride is tested against): the same tokens
//! (`//` line comments, numbers `[-+]?\d+\.?\d*([eE][+-]?\d+)?`, words `[A-Za-z0-9_]+`,
//! strings `"…"` with `\"` for a quote) and the same statement shapes.
//!
//! Read: `BO_` messages with their `SG_` signals (multiplexer indicators `M`, `mN`, `mNM`),
//! `SIG_VALTYPE_` (float signals), `SG_MUL_VAL_` (extended multiplexing), `BA_DEF_`,
//! `BA_DEF_DEF_` and `BA_` (attributes: `VFrameFormat`, long names). Skipped, as whole
//! statements up to their `;`: `CM_`, `VAL_`, `VAL_TABLE_`, `BO_TX_BU_`, `SIG_GROUP_`, `EV_`,
//! relation attributes and the other optional sections. `VERSION`, `NS_`, `BS_`, `BU_` are
//! read and dropped. A skipped statement that runs into the start of another statement (a
//! missing `;`) is an error, so a message can never be swallowed silently.

use serde::{Deserialize, Serialize};

use super::signal::ByteOrder;

/// Text encoding of a DBC file (`source.can.dbc_encoding`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub enum DbcEncoding {
    /// Windows-1252, cantools' default for DBC files (and what Vector's tools write). The five
    /// bytes the code page leaves undefined (0x81, 0x8D, 0x8F, 0x90, 0x9D) read as U+FFFD, as
    /// Python's `cp1252` codec with `errors='replace'` (cantools) reads them.
    #[default]
    #[serde(rename = "cp1252", alias = "windows-1252")]
    Cp1252,
    /// ISO 8859-1: every byte is the code point of the same value.
    #[serde(rename = "latin1", alias = "iso-8859-1")]
    Latin1,
    /// UTF-8; an invalid byte sequence is refused with its byte offset.
    #[serde(rename = "utf-8", alias = "utf8")]
    Utf8,
}

impl DbcEncoding {
    pub fn name(self) -> &'static str {
        match self {
            DbcEncoding::Cp1252 => "cp1252",
            DbcEncoding::Latin1 => "latin1",
            DbcEncoding::Utf8 => "utf-8",
        }
    }

    /// Decode `bytes`; `Err(offset)` is the first invalid byte (UTF-8 only).
    pub fn decode(self, bytes: &[u8]) -> Result<String, usize> {
        match self {
            DbcEncoding::Utf8 => std::str::from_utf8(bytes)
                .map(str::to_owned)
                .map_err(|e| e.valid_up_to()),
            DbcEncoding::Latin1 => Ok(bytes.iter().map(|&b| char::from(b)).collect()),
            DbcEncoding::Cp1252 => Ok(bytes.iter().map(|&b| cp1252_char(b)).collect()),
        }
    }

    /// One byte per character: a character index is a byte offset of the file.
    fn single_byte(self) -> bool {
        !matches!(self, DbcEncoding::Utf8)
    }
}

/// Windows-1252 byte → character (Unicode's `bestfit1252`/`cp1252.txt` mapping for 0x80–0x9F;
/// all other bytes are Latin-1).
fn cp1252_char(b: u8) -> char {
    const HIGH: [char; 32] = [
        '€', '\u{FFFD}', '‚', 'ƒ', '„', '…', '†', '‡', 'ˆ', '‰', 'Š', '‹', 'Œ', '\u{FFFD}', 'Ž',
        '\u{FFFD}', '\u{FFFD}', '‘', '’', '“', '”', '•', '–', '—', '˜', '™', 'š', '›', 'œ',
        '\u{FFFD}', 'ž', 'Ÿ',
    ];
    match b {
        0x80..=0x9F => HIGH[usize::from(b - 0x80)],
        _ => char::from(b),
    }
}

/// Where and why the DBC text did not parse.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("line {line}, column {column} (byte offset {byte_offset}): {message}")]
pub struct SyntaxError {
    pub line: usize,
    pub column: usize,
    pub byte_offset: usize,
    pub message: String,
}

/// Multiplexer indicator of an `SG_` line.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MuxIndicator {
    /// No indicator.
    Plain,
    /// `M`: this signal is a multiplexer.
    Multiplexer,
    /// `mN`: present when the multiplexer's raw value is `N`.
    Multiplexed(u64),
    /// `mNM`: present when its multiplexer's raw value is `N`, and itself a multiplexer.
    MultiplexedMultiplexer(u64),
}

impl MuxIndicator {
    pub fn is_multiplexer(self) -> bool {
        matches!(
            self,
            MuxIndicator::Multiplexer | MuxIndicator::MultiplexedMultiplexer(_)
        )
    }
    /// The `N` of `mN` / `mNM`.
    pub fn value(self) -> Option<u64> {
        match self {
            MuxIndicator::Multiplexed(n) | MuxIndicator::MultiplexedMultiplexer(n) => Some(n),
            _ => None,
        }
    }
}

/// One `SG_` line.
#[derive(Debug, Clone, PartialEq)]
pub struct SignalDef {
    pub name: String,
    pub mux: MuxIndicator,
    pub start_bit: u32,
    pub length: u32,
    pub byte_order: ByteOrder,
    pub signed: bool,
    pub scale: f64,
    pub offset: f64,
    pub min: f64,
    pub max: f64,
    pub unit: String,
    pub receivers: Vec<String>,
    /// 1-based line of the `SG_`.
    pub line: usize,
}

/// One `BO_` block.
#[derive(Debug, Clone, PartialEq)]
pub struct MessageDef {
    /// The ID exactly as written (bit 31 = extended flag).
    pub raw_id: u32,
    pub name: String,
    pub size: u32,
    pub transmitter: String,
    pub signals: Vec<SignalDef>,
    pub line: usize,
    /// `SG_` lines of this message that did not parse, left out of `signals` (cantools
    /// loads such a file too); the message cannot be decoded faithfully (see [`SkippedSignal`]).
    pub skipped: Vec<SkippedSignal>,
}

/// An `SG_` line that did not parse: skipped up to the next `SG_` or statement keyword, so
/// that one malformed line (opendbc's `vw_pq.dbc`: `SG_ MO2_Mp_Code m : …`, an `m` without
/// a number) does not refuse the other messages of the file.
#[derive(Debug, Clone, PartialEq)]
pub struct SkippedSignal {
    /// 1-based line of the `SG_`.
    pub line: usize,
    /// The line's text, trimmed.
    pub text: String,
    pub error: SyntaxError,
}

/// `SIG_VALTYPE_ <id> <signal> : <type>;` (0 integer, 1 float32, 2 float64).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ValueTypeDef {
    pub raw_id: u32,
    pub signal: String,
    pub value_type: u32,
    pub line: usize,
}

/// `SG_MUL_VAL_ <id> <signal> <multiplexer> <lo>-<hi>, …;`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct MuxValuesDef {
    pub raw_id: u32,
    pub signal: String,
    pub multiplexer: String,
    /// Inclusive ranges of the multiplexer's raw value.
    pub ranges: Vec<(u64, u64)>,
    pub line: usize,
}

/// What an attribute (`BA_`) is attached to.
#[derive(Debug, Clone, PartialEq)]
pub enum AttrTarget {
    Network,
    Node(String),
    Message(u32),
    Signal(u32, String),
    EnvVar(String),
}

/// An attribute value: a number (as written) or a string.
#[derive(Debug, Clone, PartialEq)]
pub enum AttrValue {
    Number(String),
    Str(String),
}

/// `BA_ "<name>" <target> <value>;`.
#[derive(Debug, Clone, PartialEq)]
pub struct AttrDef {
    pub name: String,
    pub target: AttrTarget,
    pub value: AttrValue,
}

/// `BA_DEF_ [BO_|SG_|BU_|EV_] "<name>" <type> <values>;` with its `BA_DEF_DEF_` default.
#[derive(Debug, Clone, PartialEq)]
pub struct AttrDefinition {
    pub name: String,
    /// `INT`, `HEX`, `FLOAT`, `STRING`, `ENUM`.
    pub type_name: String,
    /// The choices of an `ENUM`.
    pub enum_values: Vec<String>,
    pub default: Option<AttrValue>,
}

/// The statements of a DBC file springride reads.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct DbcDatabase {
    pub messages: Vec<MessageDef>,
    pub value_types: Vec<ValueTypeDef>,
    pub mux_values: Vec<MuxValuesDef>,
    pub attributes: Vec<AttrDef>,
    pub definitions: Vec<AttrDefinition>,
}

impl DbcDatabase {
    /// Parse decoded DBC text. `encoding` is only used to report byte offsets of the file.
    pub fn parse(text: &str, encoding: DbcEncoding) -> Result<Self, SyntaxError> {
        let tokens = tokenize(text).map_err(|(off, msg)| locate(text, off, encoding, msg))?;
        let mut p = Parser {
            toks: &tokens,
            pos: 0,
            db: DbcDatabase::default(),
            text,
            encoding,
        };
        p.file()
            .map_err(|(off, msg)| locate(text, off, encoding, msg))?;
        Ok(p.db)
    }

    /// The attribute `name` of message `raw_id`, else its definition's default.
    pub fn message_attribute(&self, raw_id: u32, name: &str) -> Option<&AttrValue> {
        self.attributes
            .iter()
            .rev()
            .find(|a| a.name == name && a.target == AttrTarget::Message(raw_id))
            .map(|a| &a.value)
            .or_else(|| self.definition(name).and_then(|d| d.default.as_ref()))
    }

    /// The attribute `name` of signal `signal` of message `raw_id` (no default).
    pub fn signal_attribute(&self, raw_id: u32, signal: &str, name: &str) -> Option<&AttrValue> {
        self.attributes
            .iter()
            .rev()
            .find(|a| {
                a.name == name
                    && matches!(&a.target, AttrTarget::Signal(id, s) if *id == raw_id && s == signal)
            })
            .map(|a| &a.value)
    }

    pub fn definition(&self, name: &str) -> Option<&AttrDefinition> {
        self.definitions.iter().rev().find(|d| d.name == name)
    }
}

fn locate(text: &str, off: usize, encoding: DbcEncoding, message: String) -> SyntaxError {
    let off = off.min(text.len());
    let before = &text[..off];
    let line = before.matches('\n').count() + 1;
    let line_start = before.rfind('\n').map_or(0, |i| i + 1);
    let column = text[line_start..off].chars().count() + 1;
    let byte_offset = if encoding.single_byte() {
        before.chars().count()
    } else {
        off
    };
    SyntaxError {
        line,
        column,
        byte_offset,
        message,
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Kind {
    Number,
    Word,
    Str,
    Punct(char),
}

#[derive(Debug, Clone)]
struct Token {
    kind: Kind,
    text: String,
    offset: usize,
}

type PResult<T> = Result<T, (usize, String)>;

fn tokenize(text: &str) -> PResult<Vec<Token>> {
    let b = text.as_bytes();
    let mut toks = Vec::new();
    let mut i = 0;
    let digits = |mut j: usize| {
        while j < b.len() && b[j].is_ascii_digit() {
            j += 1;
        }
        j
    };
    while i < b.len() {
        let c = b[i];
        if matches!(c, b' ' | b'\t' | b'\r' | b'\n') {
            i += 1;
            continue;
        }
        if c == b'/' && b.get(i + 1) == Some(&b'/') {
            i = text[i..].find('\n').map_or(b.len(), |n| i + n + 1);
            continue;
        }
        let start = i;
        // NUMBER: [-+]?\d+\.?\d*([eE][+-]?\d+)?
        let sign = usize::from(matches!(c, b'-' | b'+'));
        if b.get(i + sign).is_some_and(u8::is_ascii_digit) {
            let mut j = digits(i + sign);
            if b.get(j) == Some(&b'.') {
                j = digits(j + 1);
            }
            if matches!(b.get(j), Some(b'e' | b'E')) {
                let k = j + 1 + usize::from(matches!(b.get(j + 1), Some(b'-' | b'+')));
                if b.get(k).is_some_and(u8::is_ascii_digit) {
                    j = digits(k);
                }
            }
            toks.push(Token {
                kind: Kind::Number,
                text: text[start..j].to_owned(),
                offset: start,
            });
            i = j;
            continue;
        }
        if c.is_ascii_alphanumeric() || c == b'_' {
            let mut j = i;
            while j < b.len() && (b[j].is_ascii_alphanumeric() || b[j] == b'_') {
                j += 1;
            }
            toks.push(Token {
                kind: Kind::Word,
                text: text[start..j].to_owned(),
                offset: start,
            });
            i = j;
            continue;
        }
        if c == b'"' {
            let mut j = i + 1;
            let mut s = String::new();
            loop {
                match b.get(j) {
                    None => return Err((start, "string not closed by `\"`".into())),
                    Some(b'"') => break,
                    Some(b'\\') if b.get(j + 1) == Some(&b'"') => {
                        s.push('"');
                        j += 2;
                    }
                    Some(_) => {
                        let ch = text[j..].chars().next().unwrap_or('\u{FFFD}');
                        s.push(ch);
                        j += ch.len_utf8();
                    }
                }
            }
            toks.push(Token {
                kind: Kind::Str,
                text: s,
                offset: start,
            });
            i = j + 1;
            continue;
        }
        if matches!(
            c,
            b'(' | b')' | b'[' | b']' | b',' | b'|' | b'@' | b'+' | b'-' | b';' | b':'
        ) {
            toks.push(Token {
                kind: Kind::Punct(char::from(c)),
                text: char::from(c).to_string(),
                offset: start,
            });
            i += 1;
            continue;
        }
        let ch = text[i..].chars().next().unwrap_or('?');
        return Err((start, format!("unexpected character {ch:?}")));
    }
    Ok(toks)
}

/// Statements skipped up to their `;`.
const SKIPPED: &[&str] = &[
    "CM_",
    "VAL_",
    "VAL_TABLE_",
    "BO_TX_BU_",
    "SIG_GROUP_",
    "EV_",
    "ENVVAR_DATA_",
    "EV_DATA_",
    "BA_REL_",
    "BA_DEF_REL_",
    "BA_DEF_DEF_REL_",
    "BA_SGTYPE_",
    "BA_DEF_SGTYPE_",
    "SGTYPE_",
    "SGTYPE_VAL_",
    "SIG_TYPE_REF_",
    "SIGTYPE_VALTYPE_",
    "CAT_DEF_",
    "CAT_",
    "FILTER",
    "NS_DESC_",
];

/// Keywords that only ever start a statement (never appear inside one): meeting one while
/// skipping means the skipped statement lacked its `;`.
const STATEMENT_ONLY: &[&str] = &[
    "VERSION",
    "NS_",
    "BS_",
    "CM_",
    "BA_",
    "BA_DEF_",
    "BA_DEF_DEF_",
    "VAL_",
    "VAL_TABLE_",
    "SIG_VALTYPE_",
    "SG_MUL_VAL_",
    "BO_TX_BU_",
    "SIG_GROUP_",
    "BA_REL_",
    "BA_DEF_REL_",
    "BA_DEF_DEF_REL_",
];

/// Keywords that end a message's signal list or a node list.
fn is_keyword(s: &str) -> bool {
    matches!(s, "BO_" | "SG_" | "BU_" | "EV_")
        || SKIPPED.contains(&s)
        || STATEMENT_ONLY.contains(&s)
}

struct Parser<'a> {
    toks: &'a [Token],
    pos: usize,
    db: DbcDatabase,
    text: &'a str,
    encoding: DbcEncoding,
}

impl Parser<'_> {
    fn peek(&self) -> Option<&Token> {
        self.toks.get(self.pos)
    }
    fn peek_at(&self, n: usize) -> Option<&Token> {
        self.toks.get(self.pos + n)
    }
    fn end_offset(&self) -> usize {
        self.text.len()
    }
    fn here(&self) -> usize {
        self.peek().map_or(self.end_offset(), |t| t.offset)
    }
    fn line_of(&self, off: usize) -> usize {
        self.text[..off.min(self.text.len())].matches('\n').count() + 1
    }

    fn next(&mut self, what: &str) -> PResult<Token> {
        match self.toks.get(self.pos) {
            Some(t) => {
                self.pos += 1;
                Ok(t.clone())
            }
            None => Err((
                self.end_offset(),
                format!("expected {what}, got end of file"),
            )),
        }
    }

    fn expect(&mut self, kind: Kind, what: &str) -> PResult<Token> {
        let t = self.next(what)?;
        if t.kind == kind {
            Ok(t)
        } else {
            Err((t.offset, format!("expected {what}, got `{}`", t.text)))
        }
    }

    fn punct(&mut self, c: char) -> PResult<()> {
        self.expect(Kind::Punct(c), &format!("`{c}`")).map(|_| ())
    }

    fn is_punct(&self, c: char) -> bool {
        self.peek().is_some_and(|t| t.kind == Kind::Punct(c))
    }

    fn is_word(&self, w: &str) -> bool {
        self.peek()
            .is_some_and(|t| t.kind == Kind::Word && t.text == w)
    }

    fn uint<T: TryFrom<u64>>(&mut self, what: &str) -> PResult<T> {
        let t = self.expect(Kind::Number, what)?;
        t.text
            .parse::<u64>()
            .ok()
            .and_then(|v| T::try_from(v).ok())
            .ok_or_else(|| {
                (
                    t.offset,
                    format!("{what} `{}` is not a valid integer", t.text),
                )
            })
    }

    fn float(&mut self, what: &str) -> PResult<f64> {
        let t = self.expect(Kind::Number, what)?;
        t.text
            .parse::<f64>()
            .map_err(|_| (t.offset, format!("{what} `{}` is not a number", t.text)))
    }

    fn message_id(&mut self) -> PResult<u32> {
        self.uint("message ID (at most 32 bits)")
    }

    fn file(&mut self) -> PResult<()> {
        while let Some(t) = self.peek().cloned() {
            if t.kind != Kind::Word {
                return Err((
                    t.offset,
                    format!("expected a statement keyword, got `{}`", t.text),
                ));
            }
            self.pos += 1;
            match t.text.as_str() {
                "VERSION" => {
                    self.expect(Kind::Str, "version string")?;
                }
                "NS_" => {
                    self.punct(':')?;
                    // cantools: everything up to the token followed by `:` (i.e. `BS_:`).
                    while self.peek().is_some()
                        && !self.peek_at(1).is_some_and(|n| n.kind == Kind::Punct(':'))
                    {
                        self.pos += 1;
                    }
                }
                "BS_" => {
                    self.punct(':')?;
                    if self.peek().is_some_and(|t| t.kind == Kind::Number) {
                        // Obsolete baudrate:BTR1,BTR2.
                        self.pos += 1;
                        self.punct(':')?;
                        self.expect(Kind::Number, "BTR1")?;
                        self.punct(',')?;
                        self.expect(Kind::Number, "BTR2")?;
                    }
                }
                "BU_" => {
                    self.punct(':')?;
                    while self
                        .peek()
                        .is_some_and(|t| t.kind == Kind::Word && !is_keyword(&t.text))
                    {
                        self.pos += 1;
                    }
                }
                "BO_" => self.message(t.offset)?,
                "SG_" => return Err((t.offset, "`SG_` outside a `BO_` message".into())),
                "SIG_VALTYPE_" => {
                    let raw_id = self.message_id()?;
                    let signal = self.expect(Kind::Word, "signal name")?.text;
                    self.punct(':')?;
                    let value_type = self.uint("signal value type")?;
                    self.punct(';')?;
                    self.db.value_types.push(ValueTypeDef {
                        raw_id,
                        signal,
                        value_type,
                        line: self.line_of(t.offset),
                    });
                }
                "SG_MUL_VAL_" => self.mux_values(t.offset)?,
                "BA_" => self.attribute()?,
                "BA_DEF_" => self.attribute_definition()?,
                "BA_DEF_DEF_" => {
                    let name = self.expect(Kind::Str, "attribute name")?.text;
                    let value = self.attr_value()?;
                    self.punct(';')?;
                    match self
                        .db
                        .definitions
                        .iter_mut()
                        .rev()
                        .find(|d| d.name == name)
                    {
                        Some(d) => d.default = Some(value),
                        None => self.db.definitions.push(AttrDefinition {
                            name,
                            type_name: String::new(),
                            enum_values: Vec::new(),
                            default: Some(value),
                        }),
                    }
                }
                k if SKIPPED.contains(&k) => self.skip_statement(&t)?,
                other => {
                    return Err((t.offset, format!("unknown statement keyword `{other}`")));
                }
            }
        }
        Ok(())
    }

    /// Skip to the `;` ending the statement started by `start`.
    fn skip_statement(&mut self, start: &Token) -> PResult<()> {
        loop {
            let Some(t) = self.peek() else {
                return Err((
                    start.offset,
                    format!("`{}` statement not ended by `;`", start.text),
                ));
            };
            if t.kind == Kind::Punct(';') {
                self.pos += 1;
                return Ok(());
            }
            if t.kind == Kind::Word && STATEMENT_ONLY.contains(&t.text.as_str()) {
                return Err((
                    start.offset,
                    format!(
                        "`{}` statement not ended by `;` before `{}` on line {}",
                        start.text,
                        t.text,
                        self.line_of(t.offset)
                    ),
                ));
            }
            self.pos += 1;
        }
    }

    fn message(&mut self, start: usize) -> PResult<()> {
        let raw_id = self.message_id()?;
        let name = self.expect(Kind::Word, "message name")?.text;
        self.punct(':')?;
        let size = self.uint("message size")?;
        let transmitter = self.expect(Kind::Word, "transmitter node")?.text;
        let mut signals = Vec::new();
        let mut skipped = Vec::new();
        while self.is_word("SG_") {
            let off = self.here();
            self.pos += 1;
            match self.signal(off) {
                Ok(s) => signals.push(s),
                Err((at, why)) => {
                    // Resynchronise at the next `SG_` or statement keyword (a receiver list
                    // holds no keyword; a missing `;` elsewhere is still an error).
                    while self
                        .peek()
                        .is_some_and(|t| !(t.kind == Kind::Word && is_keyword(&t.text)))
                    {
                        self.pos += 1;
                    }
                    let line_start = self.text[..off].rfind('\n').map_or(0, |i| i + 1);
                    let line_end = self.text[off..]
                        .find('\n')
                        .map_or(self.text.len(), |i| off + i);
                    skipped.push(SkippedSignal {
                        line: self.line_of(off),
                        text: self.text[line_start..line_end].trim().to_owned(),
                        error: locate(self.text, at, self.encoding, why),
                    });
                }
            }
        }
        self.db.messages.push(MessageDef {
            raw_id,
            name,
            size,
            transmitter,
            signals,
            line: self.line_of(start),
            skipped,
        });
        Ok(())
    }

    fn signal(&mut self, start: usize) -> PResult<SignalDef> {
        let name = self.expect(Kind::Word, "signal name")?.text;
        let mux = if self.peek().is_some_and(|t| t.kind == Kind::Word) {
            let t = self.next("multiplexer indicator")?;
            parse_mux(&t.text).ok_or_else(|| {
                (
                    t.offset,
                    format!(
                        "signal `{name}`: `{}` is not a multiplexer indicator (M, mN, mNM)",
                        t.text
                    ),
                )
            })?
        } else {
            MuxIndicator::Plain
        };
        self.punct(':')?;
        let start_bit = self.uint("start bit")?;
        self.punct('|')?;
        let length = self.uint("signal length")?;
        self.punct('@')?;
        let order_tok = self.expect(Kind::Number, "byte order (0 or 1)")?;
        let byte_order = match order_tok.text.as_str() {
            "0" => ByteOrder::BigEndian,
            "1" => ByteOrder::LittleEndian,
            other => {
                return Err((
                    order_tok.offset,
                    format!("signal `{name}`: byte order `{other}` is not 0 or 1"),
                ))
            }
        };
        let signed = match self.next("`+` or `-`")? {
            t if t.kind == Kind::Punct('+') => false,
            t if t.kind == Kind::Punct('-') => true,
            t => return Err((t.offset, format!("expected `+` or `-`, got `{}`", t.text))),
        };
        self.punct('(')?;
        let scale = self.float("scale")?;
        self.punct(',')?;
        let offset = self.float("offset")?;
        self.punct(')')?;
        self.punct('[')?;
        let min = self.float("minimum")?;
        self.punct('|')?;
        let max = self.float("maximum")?;
        self.punct(']')?;
        let unit = self.expect(Kind::Str, "unit string")?.text;
        let mut receivers = Vec::new();
        while let Some(t) = self.peek() {
            if t.kind == Kind::Word && !is_keyword(&t.text) {
                receivers.push(t.text.clone());
                self.pos += 1;
                if self.is_punct(',') {
                    self.pos += 1;
                }
            } else {
                break;
            }
        }
        Ok(SignalDef {
            name,
            mux,
            start_bit,
            length,
            byte_order,
            signed,
            scale,
            offset,
            min,
            max,
            unit,
            receivers,
            line: self.line_of(start),
        })
    }

    fn mux_values(&mut self, start: usize) -> PResult<()> {
        let raw_id = self.message_id()?;
        let signal = self.expect(Kind::Word, "signal name")?.text;
        let multiplexer = self.expect(Kind::Word, "multiplexer name")?.text;
        let mut ranges = Vec::new();
        loop {
            let lo: u64 = self.uint("multiplexer range start")?;
            // `1-3` tokenizes as 1, -3 (a signed number); `1 - 3` as 1, `-`, 3.
            let hi_tok = self.expect_any_number_or_dash()?;
            let hi = hi_tok
                .1
                .trim_start_matches('-')
                .parse::<u64>()
                .map_err(|_| {
                    (
                        hi_tok.0,
                        format!("bad multiplexer range end `{}`", hi_tok.1),
                    )
                })?;
            if hi < lo {
                return Err((hi_tok.0, format!("multiplexer range {lo}-{hi} is empty")));
            }
            ranges.push((lo, hi));
            if self.is_punct(',') {
                self.pos += 1;
                continue;
            }
            self.punct(';')?;
            break;
        }
        self.db.mux_values.push(MuxValuesDef {
            raw_id,
            signal,
            multiplexer,
            ranges,
            line: self.line_of(start),
        });
        Ok(())
    }

    /// The `-hi` of a multiplexer range: a negative number token, or `-` then a number.
    fn expect_any_number_or_dash(&mut self) -> PResult<(usize, String)> {
        let t = self.next("`-` and the range end")?;
        match t.kind {
            Kind::Number if t.text.starts_with('-') => Ok((t.offset, t.text)),
            Kind::Punct('-') => {
                let n = self.expect(Kind::Number, "range end")?;
                Ok((n.offset, n.text))
            }
            _ => Err((
                t.offset,
                format!("expected `-` and the range end, got `{}`", t.text),
            )),
        }
    }

    fn attr_value(&mut self) -> PResult<AttrValue> {
        let t = self.next("attribute value")?;
        match t.kind {
            Kind::Number => Ok(AttrValue::Number(t.text)),
            Kind::Str => Ok(AttrValue::Str(t.text)),
            _ => Err((
                t.offset,
                format!("expected an attribute value, got `{}`", t.text),
            )),
        }
    }

    fn attribute(&mut self) -> PResult<()> {
        let name = self.expect(Kind::Str, "attribute name")?.text;
        let target = match self.peek() {
            Some(t) if t.kind == Kind::Word => {
                let w = self.next("attribute target")?;
                match w.text.as_str() {
                    "BO_" => AttrTarget::Message(self.message_id()?),
                    "SG_" => {
                        let id = self.message_id()?;
                        AttrTarget::Signal(id, self.expect(Kind::Word, "signal name")?.text)
                    }
                    "BU_" => AttrTarget::Node(self.expect(Kind::Word, "node name")?.text),
                    "EV_" => AttrTarget::EnvVar(self.expect(Kind::Word, "variable name")?.text),
                    other => return Err((w.offset, format!("unknown attribute target `{other}`"))),
                }
            }
            _ => AttrTarget::Network,
        };
        let value = self.attr_value()?;
        self.punct(';')?;
        self.db.attributes.push(AttrDef {
            name,
            target,
            value,
        });
        Ok(())
    }

    fn attribute_definition(&mut self) -> PResult<()> {
        if self.peek().is_some_and(|t| {
            t.kind == Kind::Word && matches!(t.text.as_str(), "BO_" | "SG_" | "BU_" | "EV_")
        }) {
            self.pos += 1;
        }
        let name = self.expect(Kind::Str, "attribute name")?.text;
        let type_name = self.expect(Kind::Word, "attribute type")?.text;
        let mut enum_values = Vec::new();
        loop {
            let t = self.next("`;`")?;
            match t.kind {
                Kind::Punct(';') => break,
                Kind::Str => enum_values.push(t.text),
                Kind::Number | Kind::Punct(',') | Kind::Punct('-') | Kind::Punct('+') => {}
                _ => {
                    return Err((
                        t.offset,
                        format!("attribute definition `{name}`: unexpected `{}`", t.text),
                    ))
                }
            }
        }
        let default = self
            .db
            .definitions
            .iter()
            .rev()
            .find(|d| d.name == name)
            .and_then(|d| d.default.clone());
        self.db.definitions.push(AttrDefinition {
            name,
            type_name,
            enum_values,
            default,
        });
        Ok(())
    }
}

fn parse_mux(s: &str) -> Option<MuxIndicator> {
    if s == "M" {
        return Some(MuxIndicator::Multiplexer);
    }
    let rest = s.strip_prefix('m')?;
    let (num, both) = match rest.strip_suffix('M') {
        Some(n) => (n, true),
        None => (rest, false),
    };
    if num.is_empty() || !num.bytes().all(|b| b.is_ascii_digit()) {
        return None;
    }
    let n = num.parse().ok()?;
    Some(if both {
        MuxIndicator::MultiplexedMultiplexer(n)
    } else {
        MuxIndicator::Multiplexed(n)
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(text: &str) -> Result<DbcDatabase, SyntaxError> {
        DbcDatabase::parse(text, DbcEncoding::Utf8)
    }

    #[test]
    fn cp1252_decodes_the_high_range_like_python() {
        // Python: bytes(range(0x80, 0xA0)).decode('cp1252', errors='replace')
        let s = DbcEncoding::Cp1252
            .decode(&[0x80, 0x81, 0x96, 0xB2, 0xFC, 0x9F])
            .unwrap();
        assert_eq!(s, "€\u{FFFD}–²üŸ");
        assert_eq!(
            DbcEncoding::Latin1.decode(&[0x80, 0xB2]).unwrap(),
            "\u{80}²"
        );
        assert_eq!(DbcEncoding::Utf8.decode(b"ab\xB2c"), Err(2));
    }

    #[test]
    fn full_id_signals_and_mux_markers() {
        let db = parse(
            "VERSION \"\"\nNS_ :\n\tCM_\n\tBA_\nBS_:\nBU_: A B\n\
             BO_ 418378289 NoFlag: 8 A\n\
             \x20SG_ Mux M : 0|4@1+ (1,0) [0|15] \"\" B\n\
             \x20SG_ Sub m3M : 4|4@1+ (1,0) [0|0] \"\" B\n\
             \x20SG_ X m12 : 23|16@0- (0.01,-0.5) [-1e+02|1E2] \"m/s\\\"2\" A,B\n\
             CM_ SG_ 418378289 X \"a; b \\\" BO_ 1 c\";\n\
             SG_MUL_VAL_ 418378289 X Sub 1-3, 5 - 5;\n\
             SIG_VALTYPE_ 418378289 X : 2;\n\
             BA_DEF_ BO_ \"VFrameFormat\" ENUM \"StandardCAN\",\"ExtendedCAN\";\n\
             BA_DEF_DEF_ \"VFrameFormat\" \"StandardCAN\";\n\
             BA_ \"VFrameFormat\" BO_ 418378289 1;\n",
        )
        .unwrap();
        let m = &db.messages[0];
        assert_eq!(m.raw_id, 418_378_289); // > u16: kept whole
        assert_eq!(m.signals.len(), 3);
        assert_eq!(m.signals[0].mux, MuxIndicator::Multiplexer);
        assert_eq!(m.signals[1].mux, MuxIndicator::MultiplexedMultiplexer(3));
        let x = &m.signals[2];
        assert_eq!(x.mux, MuxIndicator::Multiplexed(12));
        assert_eq!((x.start_bit, x.length), (23, 16));
        assert_eq!(x.byte_order, ByteOrder::BigEndian);
        assert!(x.signed);
        assert_eq!(
            (x.scale, x.offset, x.min, x.max),
            (0.01, -0.5, -100.0, 100.0)
        );
        assert_eq!(x.unit, "m/s\"2");
        assert_eq!(x.receivers, ["A", "B"]);
        assert_eq!(x.line, 10);
        assert_eq!(db.mux_values[0].ranges, [(1, 3), (5, 5)]);
        assert_eq!(db.value_types[0].value_type, 2);
        assert_eq!(
            db.message_attribute(418_378_289, "VFrameFormat"),
            Some(&AttrValue::Number("1".into()))
        );
        assert_eq!(
            db.message_attribute(7, "VFrameFormat"),
            Some(&AttrValue::Str("StandardCAN".into()))
        );
    }

    #[test]
    fn errors_name_line_and_offset() {
        // A malformed `SG_` line is skipped, kept with its message, line and error.
        let db = parse("BO_ 1 M: 8 A\n SG_ X : 0|8@2+ (1,0) [0|0] \"\" A\n SG_ Y : 8|8@1+ (1,0) [0|0] \"\" A\nBO_ 2 N: 8 A\n").unwrap();
        let m = &db.messages[0];
        assert_eq!(
            m.signals.iter().map(|s| &s.name[..]).collect::<Vec<_>>(),
            ["Y"]
        );
        let bad = &m.skipped[0];
        assert_eq!((bad.line, bad.error.line, bad.error.column), (2, 2, 14));
        assert_eq!(bad.text, "SG_ X : 0|8@2+ (1,0) [0|0] \"\" A");
        assert!(bad.error.message.contains("byte order"), "{}", bad.error);
        assert_eq!(db.messages[1].name, "N");
        // A comment without `;` must not swallow the next message.
        let e = parse("CM_ BO_ 1 \"x\"\nVAL_ 1 X 0 \"a\" ;\nBO_ 2 N: 8 A\n").unwrap_err();
        assert_eq!(e.line, 1);
        assert!(e.message.contains("not ended by `;`"), "{e}");
        let e = parse("BO_ 99999999999 M: 8 A\n").unwrap_err();
        assert!(e.message.contains("message ID"), "{e}");
        // Byte offsets count file bytes: in CP1252 'ü' is one byte.
        let text = DbcEncoding::Cp1252.decode(b"CM_ \"\xFC\"; ?").unwrap();
        let e = DbcDatabase::parse(&text, DbcEncoding::Cp1252).unwrap_err();
        assert_eq!(e.byte_offset, 9);
    }
}
