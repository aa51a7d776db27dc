//! The daemon end to end on a real vcan: a sender task feeds `springride run` with a CAN
//! config; the MCAP it writes is read back with `springride::recording::read_events`.

mod e2e {
    use std::io::{BufRead, BufReader};
    use std::path::PathBuf;
    use std::process::{Command, Stdio};
    use std::time::{Duration, Instant};

    use socketcan::{CanDataFrame, CanFrame, CanSocket, EmbeddedFrame, Socket, StandardId};
    use springride::event::SourceEvent;
    use springride::recording::RecordedEvent;

    const G: f64 = 9.80665;

    fn iface() -> String {
        std::env::var("SPRINGRIDE_VCAN").unwrap_or_else(|_| "vcan0".into())
    }

    fn springride_bin() -> PathBuf {
        std::env::var_os("SPRINGRIDE_BIN")
            .map(PathBuf::from)
            .unwrap_or_else(|| PathBuf::from(env!("CARGO_BIN_EXE_springride")))
    }

    #[test]
    #[ignore = "needs a vcan interface: run tests/vcan-vm/run"]
    fn daemon_records_every_can_frame_to_mcap() {
        let dir = tempfile::tempdir().unwrap();
        let config = dir.path().join("can.toml");
        let out_dir = dir.path().join("rec");
        std::fs::create_dir_all(&out_dir).unwrap();
        std::fs::write(
            &config,
            format!(
                r#"[vehicle]
name = "vcan-e2e"
sensor_position = "front-left lower control arm"
[source]
kind = "can"
[source.can]
interface = "{}"
mps2_per_unit = 9.80665
[source.can.signal]
id = 0x123
start_bit = 0
length = 16
signed = true
scale = 0.001
[source.can.counter]
start_bit = 16
length = 16
[recorder]
output_dir = "{}"
# The VM's /tmp is a RAM disk of a few hundred MB: lower the free-space floor.
min_free_bytes = 1048576
resume_margin_bytes = 1048576
"#,
                iface(),
                out_dir.display()
            ),
        )
        .unwrap();
        let mut child = Command::new(springride_bin())
            .args(["run", "--config"])
            .arg(&config)
            .arg("--output-dir")
            .arg(&out_dir)
            .args(["--duration", "8"])
            .env("RUST_LOG", "info")
            .stderr(Stdio::piped())
            .stdout(Stdio::null())
            .spawn()
            .expect("start springride run");
        // Wait for the source's "CAN source connected" log line (or 4 s).
        let stderr = child.stderr.take().unwrap();
        let (ready_tx, ready_rx) = std::sync::mpsc::channel();
        let log = std::thread::spawn(move || {
            let mut lines = Vec::new();
            for line in BufReader::new(stderr).lines().map_while(Result::ok) {
                if line.contains("CAN source connected") {
                    let _ = ready_tx.send(());
                }
                lines.push(line);
            }
            lines
        });
        let _ = ready_rx.recv_timeout(Duration::from_secs(4));
        let tx = CanSocket::open(&iface()).unwrap();
        let n: u32 = 2000;
        let start = Instant::now();
        for i in 0..n {
            let due = start + Duration::from_secs_f64(f64::from(i) / 1000.0);
            if let Some(w) = due.checked_duration_since(Instant::now()) {
                std::thread::sleep(w);
            }
            let v = (((i % 2000) as i16) - 1000).to_le_bytes();
            let c = (i as u16).to_le_bytes();
            let f = CanDataFrame::new(
                StandardId::new(0x123).unwrap(),
                &[v[0], v[1], c[0], c[1], 0, 0, 0, 0],
            )
            .unwrap();
            tx.write_frame(&CanFrame::Data(f)).unwrap();
        }
        let status = child.wait().unwrap();
        let log = log.join().unwrap();
        assert!(
            status.success(),
            "springride run failed: {status}\n{}",
            log.join("\n")
        );
        let mcaps: Vec<_> = walk(&out_dir)
            .into_iter()
            .filter(|p| p.extension().is_some_and(|e| e == "mcap"))
            .collect();
        assert!(!mcaps.is_empty(), "no MCAP in {}", out_dir.display());
        let mut samples = Vec::new();
        for p in &mcaps {
            for ev in springride::recording::read_events(p).unwrap() {
                if let RecordedEvent::Source(SourceEvent::Sample(s)) = ev.unwrap() {
                    samples.push(s);
                }
            }
        }
        samples.sort_by_key(|s| s.seq);
        assert_eq!(samples.len(), n as usize, "every frame recorded");
        for (i, s) in samples.iter().enumerate() {
            assert_eq!(s.seq, i as u64);
            let want = f64::from(((i as u32 % 2000) as i16) - 1000) * 0.001 * G;
            assert!(
                (s.az_mps2 - want).abs() < 1e-6,
                "sample {i}: {} vs {want}",
                s.az_mps2
            );
        }
    }

    fn walk(dir: &std::path::Path) -> Vec<PathBuf> {
        let mut out = Vec::new();
        if let Ok(rd) = std::fs::read_dir(dir) {
            for e in rd.flatten() {
                let p = e.path();
                if p.is_dir() {
                    out.extend(walk(&p));
                } else {
                    out.push(p);
                }
            }
        }
        out
    }
}
