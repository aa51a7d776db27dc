//! The control protocol (`springride ctl`, the daemon's control socket): JSON Lines, one
//! request object per line, one reply object per line, in order.
//!
//! ```text
//! → {"id":7,"cmd":"mark","label":"pave"}
//! ← {"id":7,"ok":true,"label":"pave","time_s":12.345,"segment":3}
//! → {"cmd":"nope"}
//! ← {"ok":false,"error":"unknown cmd \"nope\" (status, mark, end, note, split, snapshot)"}
//! ```
//!
//! Request keys: `cmd` (required), `id` (optional unsigned integer, echoed in the reply),
//! `token` (the TCP listener's bearer token; ignored on the Unix socket), and per command
//! `label` (`mark`), `text` (`note`), `before_s` / `after_s` (`snapshot`). Unknown keys are an
//! error (a typo must not be silently ignored). A reply is `{"id":…,"ok":true,…}` with the
//! command's fields, or `{"id":…,"ok":false,"error":"…"}`.
//!
//! [`RequestDecoder`] is sans-IO: bytes in ([`RequestDecoder::push`]), requests and errors out
//! ([`RequestDecoder::poll`]). A line is at most [`MAX_LINE_BYTES`] with its `\n`; a longer one
//! is one [`RequestError::TooLong`] (the server replies and closes: it is fatal, see
//! [`RequestError::is_fatal`]). Blank lines are skipped. Every byte is accounted for:
//! [`ByteCounts::total`] = bytes pushed.

use super::lines::{LineBuffer, LineStep};

/// The longest request line, its `\n` included, bytes.
pub const MAX_LINE_BYTES: usize = 4096;

/// What the daemon is asked to do.
#[derive(Debug, Clone, PartialEq)]
pub enum Command {
    /// Source state, samples, file, segment, free disk, drops, alarms.
    Status,
    /// Close the open segment and start one labelled `label` at the latest sample.
    Mark { label: String },
    /// Close the open labelled segment (what follows is unlabelled, as before a first marker).
    End,
    /// A `foxglove.Log` on `/notes` at the current data time.
    Note { text: String },
    /// Finalise the current recording file and open the next.
    Split,
    /// Write a snapshot file of `before_s` before and `after_s` after now.
    Snapshot {
        before_s: Option<f64>,
        after_s: Option<f64>,
    },
}

impl Command {
    /// The `cmd` key's value.
    pub fn name(&self) -> &'static str {
        match self {
            Command::Status => "status",
            Command::Mark { .. } => "mark",
            Command::End => "end",
            Command::Note { .. } => "note",
            Command::Split => "split",
            Command::Snapshot { .. } => "snapshot",
        }
    }
}

/// One request line.
#[derive(Debug, Clone, PartialEq)]
pub struct Request {
    pub id: Option<u64>,
    /// The bearer token (TCP listener).
    pub token: Option<String>,
    pub command: Command,
}

/// A request line as written: every key optional, unknown keys refused.
#[derive(Debug, Default, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct Wire {
    #[serde(skip_serializing_if = "Option::is_none")]
    id: Option<u64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    cmd: Option<String>,
    #[serde(skip_serializing_if = "Option::is_none")]
    token: Option<String>,
    #[serde(skip_serializing_if = "Option::is_none")]
    label: Option<String>,
    #[serde(skip_serializing_if = "Option::is_none")]
    text: Option<String>,
    #[serde(skip_serializing_if = "Option::is_none")]
    before_s: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    after_s: Option<f64>,
}

/// Why a line is not a request.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum RequestError {
    #[error("request line {line} longer than {max} bytes")]
    TooLong { line: u64, max: usize },
    #[error("request line {line} is not UTF-8")]
    NotUtf8 { line: u64 },
    #[error("request line {line}: not a JSON request: {message}")]
    Json { line: u64, message: String },
    /// A service call's request (the live view) that is not one.
    #[error("service request: {message}")]
    Call { message: String },
    #[error("request line {line}: {message}")]
    Invalid {
        line: u64,
        /// The request's `id`, when it had a valid one.
        id: Option<u64>,
        message: String,
    },
}

impl RequestError {
    /// The connection cannot go on (an over-long line: the server replies and closes).
    pub fn is_fatal(&self) -> bool {
        matches!(self, RequestError::TooLong { .. })
    }

    /// The request's `id`, if it was readable.
    pub fn id(&self) -> Option<u64> {
        match self {
            RequestError::Invalid { id, .. } => *id,
            _ => None,
        }
    }
}

/// Where every input byte went.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct ByteCounts {
    /// Lines that were requests (their `\n` included).
    pub requests: u64,
    /// Lines that were errors (not UTF-8, not JSON, invalid).
    pub bad: u64,
    /// Blank lines.
    pub blank: u64,
    /// Over-long lines' bytes, dropped.
    pub dropped: u64,
    /// Pushed but not yet taken as a line.
    pub buffered: u64,
}

impl ByteCounts {
    /// Every byte pushed.
    pub fn total(&self) -> u64 {
        self.requests + self.bad + self.blank + self.dropped + self.buffered
    }
}

/// What [`RequestDecoder::poll`] found.
#[derive(Debug, Clone, PartialEq)]
pub enum RequestStep {
    Request(Request),
    Error(RequestError),
    /// No complete line buffered: push more (or finish).
    NeedData,
    /// The input ended and every line was taken.
    End,
}

/// Sans-IO request parser; see the module docs.
#[derive(Debug)]
pub struct RequestDecoder {
    lines: LineBuffer,
    counts: ByteCounts,
}

impl Default for RequestDecoder {
    fn default() -> Self {
        Self::new()
    }
}

impl RequestDecoder {
    /// A decoder with lines of at most [`MAX_LINE_BYTES`].
    pub fn new() -> Self {
        RequestDecoder {
            lines: LineBuffer::new(MAX_LINE_BYTES),
            counts: ByteCounts::default(),
        }
    }

    /// Copies as much of `data` as fits; returns the bytes taken (0 when the buffer is full:
    /// [`RequestDecoder::poll`] first).
    pub fn push(&mut self, data: &[u8]) -> usize {
        self.lines.push(data)
    }

    /// The input ended (a last line without `\n` is still a request).
    pub fn finish(&mut self) {
        self.lines.finish();
    }

    /// A partial line is buffered (the server's read timeout applies).
    pub fn has_partial_line(&self) -> bool {
        self.counts().buffered > 0
    }

    /// Where the bytes pushed so far went.
    pub fn counts(&self) -> ByteCounts {
        let mut c = self.counts;
        c.dropped = self.lines.bytes_dropped();
        c.buffered = self.lines.bytes_in() - c.requests - c.bad - c.blank - c.dropped;
        c
    }

    /// The next request or error, or what is needed to go on.
    pub fn poll(&mut self) -> RequestStep {
        loop {
            let line = match self.lines.next_line() {
                LineStep::Line(l) => l,
                LineStep::TooLong { number, .. } => {
                    return RequestStep::Error(RequestError::TooLong {
                        line: number,
                        max: MAX_LINE_BYTES,
                    })
                }
                LineStep::NeedData => return RequestStep::NeedData,
                LineStep::End => return RequestStep::End,
            };
            let bytes = self.lines.bytes(&line);
            let consumed = line.consumed();
            if bytes.iter().all(u8::is_ascii_whitespace) {
                self.counts.blank += consumed;
                continue;
            }
            let r = parse_line(line.number, bytes);
            match &r {
                Ok(_) => self.counts.requests += consumed,
                Err(_) => self.counts.bad += consumed,
            }
            return match r {
                Ok(req) => RequestStep::Request(req),
                Err(e) => RequestStep::Error(e),
            };
        }
    }
}

/// One line (without its `\n`) as a request.
fn parse_line(line: u64, bytes: &[u8]) -> Result<Request, RequestError> {
    let text = std::str::from_utf8(bytes).map_err(|_| RequestError::NotUtf8 { line })?;
    let w: Wire =
        serde_json::from_str(text.trim_end_matches('\r')).map_err(|e| RequestError::Json {
            line,
            message: e.to_string(),
        })?;
    let id = w.id;
    request_of(w).map_err(|message| RequestError::Invalid { line, id, message })
}

/// A Foxglove WebSocket service call's request (the live view's services, `[live]
/// allow_control`): `payload` is a request line's JSON object without `cmd` (the service
/// names the command, `cmd`), e.g. `{"label":"pave"}` for `mark`, `{"token":"…"}`; an empty
/// payload is `{}`. The same keys, checks and messages as a line; at most
/// [`MAX_LINE_BYTES`]. Errors are [`RequestError::Call`].
pub fn parse_service_request(cmd: &str, payload: &[u8]) -> Result<Request, RequestError> {
    let call = |message: String| RequestError::Call { message };
    if payload.len() > MAX_LINE_BYTES {
        return Err(call(format!(
            "request longer than {MAX_LINE_BYTES} bytes ({} bytes)",
            payload.len()
        )));
    }
    let text = std::str::from_utf8(payload).map_err(|_| call("not UTF-8".into()))?;
    let mut w: Wire = if text.trim().is_empty() {
        Wire::default()
    } else {
        serde_json::from_str(text).map_err(|e| call(format!("not a JSON request: {e}")))?
    };
    if w.cmd.is_some() {
        return Err(call(format!(
            "\"cmd\" does not go in a service call (the service names it: {cmd:?})"
        )));
    }
    w.cmd = Some(cmd.to_string());
    request_of(w).map_err(call)
}

/// A parsed request object as a request, or why not.
fn request_of(w: Wire) -> Result<Request, String> {
    let invalid = |message: String| message;
    let cmd = w
        .cmd
        .as_deref()
        .ok_or_else(|| invalid("no \"cmd\" key".into()))?;
    let refuse = |key: &str, has: bool| -> Result<(), String> {
        if has {
            Err(invalid(format!(
                "\"{key}\" does not go with \"cmd\":\"{cmd}\""
            )))
        } else {
            Ok(())
        }
    };
    let no_args = |w: &Wire| -> Result<(), String> {
        refuse("label", w.label.is_some())?;
        refuse("text", w.text.is_some())?;
        refuse("before_s", w.before_s.is_some())?;
        refuse("after_s", w.after_s.is_some())
    };
    let command = match cmd {
        "status" | "end" | "split" => {
            no_args(&w)?;
            match cmd {
                "status" => Command::Status,
                "end" => Command::End,
                _ => Command::Split,
            }
        }
        "mark" => {
            refuse("text", w.text.is_some())?;
            refuse("before_s", w.before_s.is_some())?;
            refuse("after_s", w.after_s.is_some())?;
            let label = w.label.clone().unwrap_or_default();
            if label.trim().is_empty() {
                return Err(invalid(
                    "mark needs a non-empty \"label\" (\"end\" closes a labelled segment)".into(),
                ));
            }
            if label.chars().any(char::is_control) {
                return Err(invalid("\"label\" has a control character".into()));
            }
            Command::Mark { label }
        }
        "note" => {
            refuse("label", w.label.is_some())?;
            refuse("before_s", w.before_s.is_some())?;
            refuse("after_s", w.after_s.is_some())?;
            let text = w.text.clone().unwrap_or_default();
            if text.trim().is_empty() {
                return Err(invalid("note needs a non-empty \"text\"".into()));
            }
            Command::Note { text }
        }
        "snapshot" => {
            refuse("label", w.label.is_some())?;
            refuse("text", w.text.is_some())?;
            for (key, v) in [("before_s", w.before_s), ("after_s", w.after_s)] {
                if let Some(v) = v {
                    if !(v.is_finite() && v >= 0.0) {
                        return Err(invalid(format!("\"{key}\" must be ≥ 0 s, got {v}")));
                    }
                }
            }
            Command::Snapshot {
                before_s: w.before_s,
                after_s: w.after_s,
            }
        }
        other => {
            return Err(invalid(format!(
                "unknown cmd {other:?} (status, mark, end, note, split, snapshot)"
            )))
        }
    };
    Ok(Request {
        id: w.id,
        token: w.token,
        command,
    })
}

impl Request {
    /// The request as one line, `\n` included (the client's side).
    pub fn to_line(&self) -> String {
        let mut w = Wire {
            id: self.id,
            cmd: Some(self.command.name().to_string()),
            token: self.token.clone(),
            ..Wire::default()
        };
        match &self.command {
            Command::Mark { label } => w.label = Some(label.clone()),
            Command::Note { text } => w.text = Some(text.clone()),
            Command::Snapshot { before_s, after_s } => {
                w.before_s = *before_s;
                w.after_s = *after_s;
            }
            Command::Status | Command::End | Command::Split => {}
        }
        let mut s = serde_json::to_string(&w).expect("a request serialises");
        s.push('\n');
        s
    }
}

/// A command's answer: its fields, or the error text.
pub type Reply = Result<serde_json::Map<String, serde_json::Value>, String>;

/// A reply as one line, `\n` included: `{"id":…,"ok":true,…fields}` or
/// `{"id":…,"ok":false,"error":"…"}` (`id` only when the request had one).
pub fn reply_line(id: Option<u64>, reply: &Reply) -> String {
    let mut m = serde_json::Map::new();
    if let Some(id) = id {
        m.insert("id".into(), id.into());
    }
    match reply {
        Ok(fields) => {
            m.insert("ok".into(), true.into());
            for (k, v) in fields {
                if k != "id" && k != "ok" {
                    m.insert(k.clone(), v.clone());
                }
            }
        }
        Err(e) => {
            m.insert("ok".into(), false.into());
            m.insert("error".into(), e.clone().into());
        }
    }
    let mut s = serde_json::Value::Object(m).to_string();
    s.push('\n');
    s
}

/// `a == b` in time independent of where they differ (for the bearer token; the length is
/// not secret).
pub fn constant_time_eq(a: &[u8], b: &[u8]) -> bool {
    if a.len() != b.len() {
        return false;
    }
    a.iter().zip(b).fold(0u8, |acc, (x, y)| acc | (x ^ y)) == 0
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Feed `input` in pieces of `chunk` bytes; the steps, and the counts check.
    fn decode(input: &[u8], chunk: usize) -> Vec<Result<Request, RequestError>> {
        let mut d = RequestDecoder::new();
        let mut fed = 0;
        let mut out = Vec::new();
        loop {
            match d.poll() {
                RequestStep::Request(r) => out.push(Ok(r)),
                RequestStep::Error(e) => out.push(Err(e)),
                RequestStep::NeedData if fed == input.len() => d.finish(),
                RequestStep::NeedData => {
                    fed += d.push(&input[fed..(fed + chunk).min(input.len())]);
                }
                RequestStep::End => break,
            }
        }
        assert_eq!(d.counts().total(), input.len() as u64, "every byte counted");
        assert_eq!(d.counts().buffered, 0);
        out
    }

    #[test]
    fn requests_round_trip_in_any_chunking() {
        let reqs = [
            Request {
                id: Some(7),
                token: None,
                command: Command::Mark {
                    label: "pavé".into(),
                },
            },
            Request {
                id: None,
                token: Some("t0k".into()),
                command: Command::Status,
            },
            Request {
                id: Some(1),
                token: None,
                command: Command::Snapshot {
                    before_s: Some(2.0),
                    after_s: None,
                },
            },
            Request {
                id: Some(2),
                token: None,
                command: Command::Note {
                    text: "pothole \"big\"\nleft".into(),
                },
            },
        ];
        let text: String = reqs.iter().map(Request::to_line).collect();
        for chunk in [1, 3, 17, 4096] {
            let got: Vec<Request> = decode(text.as_bytes(), chunk)
                .into_iter()
                .map(Result::unwrap)
                .collect();
            assert_eq!(got, reqs, "chunk {chunk}");
        }
    }

    #[test]
    fn bad_lines_are_errors_and_the_next_line_still_parses() {
        let input = b"{\"cmd\":\"status\"\n\xff\xfe\n\n  \n{\"id\":3,\"cmd\":\"mark\"}\n\
            {\"cmd\":\"status\",\"labl\":1}\n{\"id\":4,\"cmd\":\"fly\"}\n{\"cmd\":\"split\"}";
        let got = decode(input, 5);
        assert!(
            matches!(got[0], Err(RequestError::Json { line: 1, .. })),
            "{got:?}"
        );
        assert!(matches!(got[1], Err(RequestError::NotUtf8 { line: 2 })));
        assert!(
            matches!(&got[2], Err(e @ RequestError::Invalid { line: 5, .. }) if e.id() == Some(3)),
            "{got:?}"
        );
        assert!(matches!(got[3], Err(RequestError::Json { line: 6, .. })));
        assert!(matches!(&got[4], Err(e) if e.to_string().contains("unknown cmd \"fly\"")));
        assert_eq!(got[5].as_ref().unwrap().command, Command::Split);
        assert_eq!(got.len(), 6);
        assert!(got
            .iter()
            .all(|r| r.as_ref().err().is_none_or(|e| !e.is_fatal())));
    }

    #[test]
    fn an_over_long_line_is_one_fatal_error() {
        let mut input = vec![b'x'; 10 * MAX_LINE_BYTES];
        input.push(b'\n');
        input.extend_from_slice(b"{\"cmd\":\"end\"}\n");
        let got = decode(&input, 1000);
        assert_eq!(got.len(), 2);
        assert!(got[0].as_ref().unwrap_err().is_fatal());
        assert_eq!(got[1].as_ref().unwrap().command, Command::End);
        // Exactly the limit: a line of MAX_LINE_BYTES - 1 bytes and its `\n` fits.
        let mut ok = br#"{"cmd":"note","text":""#.to_vec();
        ok.resize(MAX_LINE_BYTES - 3, b'a');
        ok.extend_from_slice(b"\"}\n");
        assert_eq!(ok.len(), MAX_LINE_BYTES);
        assert!(decode(&ok, 64)[0].is_ok());
    }

    #[test]
    fn arguments_are_checked() {
        let one = |s: &str| decode(s.as_bytes(), 64).remove(0);
        assert!(one(r#"{"cmd":"mark","label":"  "}"#).is_err());
        assert!(one(r#"{"cmd":"mark","label":"a\u0007"}"#).is_err());
        assert!(one(r#"{"cmd":"note"}"#).is_err());
        assert!(one(r#"{"cmd":"status","label":"x"}"#).is_err());
        assert!(one(r#"{"cmd":"snapshot","before_s":-1}"#).is_err());
        assert!(one(r#"{"cmd":"end","id":-1}"#).is_err());
        assert!(one(r#"[1,2]"#).is_err());
        assert!(one(r#"{"cmd":"end","id":5}"#).is_ok());
    }

    #[test]
    fn service_requests_take_the_command_from_the_service() {
        let r = parse_service_request("mark", br#"{"label":"pave","token":"t"}"#).unwrap();
        assert_eq!(
            (r.command, r.token.as_deref()),
            (
                Command::Mark {
                    label: "pave".into()
                },
                Some("t")
            )
        );
        assert_eq!(
            parse_service_request("status", b"").unwrap().command,
            Command::Status
        );
        assert_eq!(
            parse_service_request("split", b" {} ").unwrap().command,
            Command::Split
        );
        for (cmd, payload, says) in [
            ("mark", &br#"{"label":""}"#[..], "non-empty"),
            ("mark", br#"{"cmd":"end"}"#, "does not go in a service call"),
            ("status", br#"{"label":"x"}"#, "does not go with"),
            ("note", b"{", "not a JSON request"),
            ("end", b"\xff", "UTF-8"),
            ("fly", b"{}", "unknown cmd"),
            ("snapshot", br#"{"before_s":-1}"#, "must be"),
        ] {
            let e = parse_service_request(cmd, payload).unwrap_err();
            assert!(matches!(e, RequestError::Call { .. }), "{e:?}");
            assert!(e.to_string().contains(says), "{cmd} {payload:?}: {e}");
        }
        let long = vec![b' '; MAX_LINE_BYTES + 1];
        assert!(parse_service_request("status", &long).is_err());
    }

    #[test]
    fn replies_carry_the_id_and_the_fields() {
        let mut m = serde_json::Map::new();
        m.insert("label".into(), "A".into());
        let parse = |s: String| -> serde_json::Value {
            assert!(s.ends_with('\n') && !s[..s.len() - 1].contains('\n'));
            serde_json::from_str(&s).unwrap()
        };
        assert_eq!(
            parse(reply_line(Some(7), &Ok(m))),
            serde_json::json!({"id": 7, "ok": true, "label": "A"})
        );
        assert_eq!(
            parse(reply_line(None, &Err("no".into()))),
            serde_json::json!({"ok": false, "error": "no"})
        );
        assert!(constant_time_eq(b"abc", b"abc"));
        assert!(!constant_time_eq(b"abc", b"abd"));
        assert!(!constant_time_eq(b"abc", b"ab"));
    }
}
