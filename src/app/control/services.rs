//! The control commands as the live view's Foxglove WebSocket services (`[live]
//! allow_control = true`), so the co-driver presses a button in Foxglove (the Service Call
//! panel) instead of typing `springride ctl`.
//!
//! | service                | request (JSON)                         | as `springride ctl` |
//! |------------------------|----------------------------------------|---------------------|
//! | `/springride/status`   | `{}`                                   | `status --json`     |
//! | `/springride/mark`     | `{"label":"pave"}`                     | `mark pave`         |
//! | `/springride/end`      | `{}`                                   | `end`               |
//! | `/springride/note`     | `{"text":"pothole left"}`              | `note …`            |
//! | `/springride/split`    | `{}`                                   | `split`             |
//! | `/springride/snapshot` | `{"before_s":10,"after_s":5}` (both optional) | `snapshot …` |
//!
//! Request and response encoding `json` (each service advertises a JSON Schema of both). A
//! request is a control line's object without `cmd` (the service names it; parsed by
//! [`parse_service_request`], the same checks and the fuzz suite's), plus `"token"` when
//! `[live] token_file` is set (compared in constant time; the Foxglove WebSocket protocol has
//! no authentication of its own). A call goes the way a socket request goes ([`submit`]: the
//! bounded queue to [`crate::app::daemon::DaemonCore::control`], [`await_answer`]), and its
//! response is the socket's reply object (`{"ok":true,…}`, no `id`). A malformed request, a
//! missing or wrong token, the rate limit ([`RATE_PER_S`] for all clients together, bursts of
//! [`RATE_BURST`]), a full queue or the daemon's error is a service call failure with the
//! error's text. Nothing waits on the live thread.

use std::sync::{Arc, Mutex};

use tokio::sync::mpsc;

use super::{await_answer, check_token, submit, Bucket, ControlRequest, RATE_BURST, RATE_PER_S};
use crate::codec::control::{parse_service_request, reply_line};
use crate::live::{LiveService, LiveServices, ServiceAnswer};

/// Every service's name: this and the command (`/springride/mark`).
pub const SERVICE_PREFIX: &str = "/springride/";

/// The commands offered, with their request's own properties (JSON Schema) and required keys.
const COMMANDS: [(&str, &str, &str); 6] = [
    ("status", "", ""),
    (
        "mark",
        r#","label":{"type":"string","minLength":1,"description":"the new segment's label"}"#,
        r#","required":["label"]"#,
    ),
    ("end", "", ""),
    (
        "note",
        r#","text":{"type":"string","minLength":1,"description":"the note"}"#,
        r#","required":["text"]"#,
    ),
    ("split", "", ""),
    (
        "snapshot",
        r#","before_s":{"type":"number","minimum":0,"description":"s before now (default 10)"},"after_s":{"type":"number","minimum":0,"description":"s after now (default 0)"}"#,
        "",
    ),
];

/// The response: the control socket's reply object.
const RESPONSE_SCHEMA: &str = r#"{"type":"object","properties":{"ok":{"type":"boolean"},"error":{"type":"string"}},"required":["ok"]}"#;

/// The services for a daemon whose control queue is `tx`; `token`: required in every request.
pub fn live_services(tx: mpsc::Sender<ControlRequest>, token: Option<String>) -> LiveServices {
    let services = COMMANDS
        .iter()
        .map(|(cmd, props, required)| {
            let mut title = cmd.to_string();
            title[..1].make_ascii_uppercase();
            LiveService {
                name: format!("{SERVICE_PREFIX}{cmd}"),
                schema_name: format!("springride/{title}"),
                request_schema: format!(
                    r#"{{"type":"object","additionalProperties":false,"properties":{{"token":{{"type":"string","description":"[live] token_file's token"}}{props}}}{required}}}"#
                ),
                response_schema: RESPONSE_SCHEMA.to_string(),
            }
        })
        .collect();
    let bucket = Arc::new(Mutex::new(Bucket::new()));
    let token: Option<Arc<str>> = token.map(Arc::from);
    let handler = move |service: &str, payload: &[u8], answer: ServiceAnswer| {
        let cmd = service.strip_prefix(SERVICE_PREFIX).unwrap_or(service);
        let req = match parse_service_request(cmd, payload) {
            Ok(r) => r,
            Err(e) => return answer(Err(e.to_string())),
        };
        if let Err(why) = check_token(token.as_deref(), req.token.as_deref()) {
            tracing::warn!(service, "live view service: {why}: refused");
            return answer(Err(format!("permission denied: {why}")));
        }
        if !bucket.lock().is_ok_and(|mut b| b.take()) {
            return answer(Err(format!(
                "rate limit: at most {RATE_PER_S} requests/s (bursts of {RATE_BURST})"
            )));
        }
        let name = req.command.name();
        let rx = match submit(&tx, req.command) {
            Ok(rx) => rx,
            Err(msg) => return answer(Err(msg)),
        };
        tokio::spawn(async move {
            let reply = await_answer(rx).await;
            tracing::info!(cmd = name, ok = reply.is_ok(), "live view service call");
            answer(match reply {
                Ok(fields) => Ok(reply_line(None, &Ok(fields)).trim_end().as_bytes().to_vec()),
                Err(e) => Err(e),
            });
        });
    };
    LiveServices {
        services,
        handler: Arc::new(handler),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn call(
        s: &LiveServices,
        name: &str,
        payload: &str,
    ) -> tokio::sync::oneshot::Receiver<Result<Vec<u8>, String>> {
        let (tx, rx) = tokio::sync::oneshot::channel();
        (s.handler)(
            name,
            payload.as_bytes(),
            Box::new(move |r| {
                let _ = tx.send(r);
            }),
        );
        rx
    }

    #[tokio::test]
    async fn calls_reach_the_queue_and_errors_never_wait() {
        let (tx, mut rx) = mpsc::channel(1);
        let s = live_services(tx, Some("0123456789abcdef".into()));
        assert_eq!(s.services.len(), 6);
        for d in &s.services {
            let _: serde_json::Value = serde_json::from_str(&d.request_schema).unwrap();
        }
        // Without the token, malformed: failures at once.
        let e = call(&s, "/springride/status", "{}")
            .await
            .unwrap()
            .unwrap_err();
        assert!(e.contains("token required"), "{e}");
        let e = call(&s, "/springride/mark", r#"{"token":"0123456789abcdef"}"#)
            .await
            .unwrap()
            .unwrap_err();
        assert!(e.contains("non-empty \"label\""), "{e}");
        // A good call reaches the daemon's queue; its answer is the socket's reply object.
        let answer = call(
            &s,
            "/springride/mark",
            r#"{"label":"pave","token":"0123456789abcdef"}"#,
        );
        let req = rx.recv().await.unwrap();
        assert_eq!(
            req.command,
            crate::codec::control::Command::Mark {
                label: "pave".into()
            }
        );
        // A queue (of 1) that is full: busy, at once.
        let _queued = call(&s, "/springride/end", r#"{"token":"0123456789abcdef"}"#);
        let e = call(&s, "/springride/end", r#"{"token":"0123456789abcdef"}"#)
            .await
            .unwrap()
            .unwrap_err();
        assert!(e.contains("busy"), "{e}");
        let mut m = serde_json::Map::new();
        m.insert("label".into(), "pave".into());
        req.reply.send(Ok(m)).unwrap();
        let ok = answer.await.unwrap().unwrap();
        assert_eq!(
            serde_json::from_slice::<serde_json::Value>(&ok).unwrap(),
            serde_json::json!({"ok": true, "label": "pave"})
        );
    }
}
