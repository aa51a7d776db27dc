//! A DBC file with a malformed `SG_` line (issue 24, "Bad input"): opendbc's `vw_pq.dbc` has
//! `SG_ MO2_Mp_Code m : …` (an `m` without a number) in `Motor_2`. The line is skipped, the
//! other messages decode — the same values as cantools reads on frames built here — and the
//! message holding the line is refused when the config names it, naming line and message.

use std::path::{Path, PathBuf};
use std::process::Command;

use springride::codec::dbc::DbcFile;
use springride::sources::can::{CanConfig, DbcEncoding};

use crate::common::dbc_can_config;

/// The excerpt in the shape of `vw_pq.dbc` (CP1252, see its header comment).
fn excerpt() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("fixtures/can/vw_pq_excerpt.dbc")
}

const BREMSE_2: [&str; 4] = [
    "BR2_Querbeschleunigung",
    "BR2_Geschwindigkeit",
    "BR2_Laengsbeschl",
    "BR2_Status",
];

/// A DBC (text, encoded as CP1252 when written) with one malformed line in `bad_message`.
fn dbc_text(bad_message: &str) -> String {
    let bad = |m: &str| {
        if m == bad_message {
            " SG_ X_Mp_Code m : 39|1@1+ (1,0) [0|1] \"\" Kombi\n"
        } else {
            ""
        }
    };
    format!(
        "VERSION \"\"\n\nNS_ :\n\nBS_:\n\nBU_: Motor Bremse Kombi\n\n\
         VAL_TABLE_ Zustand 1 \"Brücke\" 0 \"aus\" ;\n\n\
         BO_ 640 Motor_2: 8 Motor\n\
         {}\
         \x20SG_ MO2_Kuehlmittel : 8|8@1+ (0.75,-48) [-48|143.25] \"°C\" Kombi\n\n\
         BO_ 1440 Bremse_2: 8 Bremse\n\
         \x20SG_ BR2_Geschwindigkeit : 8|15@1+ (0.01,0) [0|326.4] \"km/h\" Kombi\n\
         {}\
         \x20SG_ BR2_Laengsbeschl : 24|10@1- (0.03125,0) [-16|15.96875] \"m/s2\" Kombi\n\n\
         CM_ SG_ 1440 BR2_Geschwindigkeit \"Geschwindigkeit über Räder\";\n",
        bad("Motor_2"),
        bad("Bremse_2"),
    )
}

/// Write `text` as CP1252 (every character here is in Latin-1's printable range).
fn write_cp1252(dir: &Path, name: &str, text: &str) -> PathBuf {
    let bytes: Vec<u8> = text
        .chars()
        .map(|c| u8::try_from(u32::from(c)).expect("a Latin-1 character"))
        .collect();
    assert!(std::str::from_utf8(&bytes).is_err(), "non-UTF-8 bytes");
    let p = dir.join(name);
    std::fs::write(&p, bytes).unwrap();
    p
}

fn tmp() -> PathBuf {
    let d = Path::new(env!("CARGO_TARGET_TMPDIR")).join("dbc_tolerant");
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn config(dbc: PathBuf, message: &str, signal: &str) -> CanConfig {
    let mut cfg = dbc_can_config(dbc, message, signal);
    cfg.dbc_encoding = DbcEncoding::Cp1252;
    cfg.mps2_per_unit = Some(1.0); // the DBC's own unit
    cfg
}

/// 8-byte frames of deterministic pseudo-random bytes (splitmix64).
fn frames(n: usize) -> Vec<[u8; 8]> {
    let mut x = 0x5EED_u64;
    (0..n)
        .map(|_| {
            x = x.wrapping_add(0x9E37_79B9_7F4A_7C15);
            let mut z = x;
            z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
            z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
            (z ^ (z >> 31)).to_le_bytes()
        })
        .collect()
}

/// cantools' physical values of `signals` of `message` in each frame (one row per frame).
fn cantools_decode(
    dbc: &Path,
    message: &str,
    signals: &[&str],
    frames: &[[u8; 8]],
) -> Vec<Vec<f64>> {
    let script = r#"
import json, sys, cantools
db = cantools.database.load_file(sys.argv[1], encoding="cp1252")
m = db.get_message_by_name(sys.argv[2])
names = sys.argv[3].split(",")
rows = []
for h in sys.argv[4:]:
    d = m.decode(bytes.fromhex(h), decode_choices=False, scaling=True)
    rows.append([float(d[n]) for n in names])
print(json.dumps({"version": cantools.__version__, "rows": rows}))
"#;
    let hex: Vec<String> = frames
        .iter()
        .map(|f| f.iter().map(|b| format!("{b:02x}")).collect())
        .collect();
    let out = Command::new("python3")
        .arg("-c")
        .arg(script)
        .arg(dbc)
        .arg(message)
        .arg(signals.join(","))
        .args(&hex)
        .output()
        .expect("run python3");
    assert!(
        out.status.success(),
        "cantools failed (run `bash .ci/test setup`: the venv target/pyenv/tests first on PATH):\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["version"], "45.1.0");
    v["rows"]
        .as_array()
        .unwrap()
        .iter()
        .map(|r| {
            r.as_array()
                .unwrap()
                .iter()
                .map(|x| x.as_f64().unwrap())
                .collect()
        })
        .collect()
}

/// Our physical values of `signals` of `message` (each resolved as a config would).
fn ours(dbc: &Path, message: &str, signals: &[&str], frames: &[[u8; 8]]) -> Vec<Vec<f64>> {
    let decoders: Vec<_> = signals
        .iter()
        .map(|s| {
            config(dbc.to_path_buf(), message, s)
                .resolve()
                .unwrap()
                .signal
        })
        .collect();
    frames
        .iter()
        .map(|f| decoders.iter().map(|d| d.physical(f).unwrap()).collect())
        .collect()
}

fn assert_same(ours: &[Vec<f64>], theirs: &[Vec<f64>]) {
    assert_eq!(ours.len(), theirs.len());
    for (i, (a, b)) in ours.iter().zip(theirs).enumerate() {
        for (x, y) in a.iter().zip(b) {
            assert!(
                (x - y).abs() <= 1e-12 * y.abs().max(1.0),
                "frame {i}: springride {x} cantools {y}"
            );
        }
    }
}

#[test]
fn malformed_line_in_an_unused_message_is_skipped_and_listed() {
    let p = write_cp1252(&tmp(), "unused_bad.dbc", &dbc_text("Motor_2"));
    let dbc = DbcFile::open(&p, DbcEncoding::Cp1252).unwrap();
    let skipped: Vec<_> = dbc.skipped_signals().collect();
    assert_eq!(skipped.len(), 1);
    let (message, bad) = skipped[0];
    assert_eq!(message, "Motor_2");
    assert_eq!(bad.line, 12);
    assert!(bad.text.starts_with("SG_ X_Mp_Code m :"), "{}", bad.text);
    assert!(
        bad.error.message.contains("multiplexer indicator"),
        "{}",
        bad.error
    );
    // The rest of Motor_2 and the other message are there.
    let names = |m: &str| -> Vec<String> {
        let db = dbc.database();
        let m = db.messages.iter().find(|x| x.name == m).unwrap();
        m.signals.iter().map(|s| s.name.clone()).collect()
    };
    assert_eq!(names("Motor_2"), ["MO2_Kuehlmittel"]);
    assert_eq!(
        names("Bremse_2"),
        ["BR2_Geschwindigkeit", "BR2_Laengsbeschl"]
    );
    // `validate` passes for a signal of the good message.
    config(p.clone(), "Bremse_2", "BR2_Geschwindigkeit")
        .validate()
        .unwrap();
    let f = frames(64);
    let sigs = ["BR2_Geschwindigkeit", "BR2_Laengsbeschl"];
    assert_same(
        &ours(&p, "Bremse_2", &sigs, &f),
        &cantools_decode(&p, "Bremse_2", &sigs, &f),
    );
}

#[test]
fn malformed_line_in_the_used_message_is_refused_naming_line_and_message() {
    let p = write_cp1252(&tmp(), "used_bad.dbc", &dbc_text("Bremse_2"));
    let err = config(p.clone(), "Bremse_2", "BR2_Geschwindigkeit")
        .validate()
        .unwrap_err()
        .to_string();
    assert!(err.contains("message `Bremse_2`"), "{err}");
    assert!(err.contains("line 16 `SG_ X_Mp_Code m :"), "{err}");
    assert!(
        err.contains("cannot decode this message faithfully"),
        "{err}"
    );
    assert!(err.contains("source.can.message"), "{err}");
    // The other message still loads.
    config(p, "Motor_2", "MO2_Kuehlmittel").validate().unwrap();
}

/// The `vw_pq.dbc`-shaped excerpt (CP1252 bytes in a value table, comments and VAL_): every
/// signal of Bremse_2 decodes as cantools decodes it.
#[test]
fn vw_pq_excerpt_decodes_bremse_2_like_cantools() {
    let p = excerpt();
    let bytes = std::fs::read(&p).unwrap();
    assert!(
        std::str::from_utf8(&bytes).is_err(),
        "the excerpt is CP1252"
    );
    let dbc = DbcFile::open(&p, DbcEncoding::Cp1252).unwrap();
    let skipped: Vec<_> = dbc
        .skipped_signals()
        .map(|(m, s)| (m.to_owned(), s.line))
        .collect();
    assert_eq!(skipped, [("Motor_2".to_owned(), 21)]);
    let f = frames(200);
    assert_same(
        &ours(&p, "Bremse_2", &BREMSE_2, &f),
        &cantools_decode(&p, "Bremse_2", &BREMSE_2, &f),
    );
    // Motor_2 itself is refused (its signals are where the bad line is).
    let err = config(p, "Motor_2", "MO2_Kuehlmittel")
        .validate()
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("message `Motor_2`") && err.contains("line 21"),
        "{err}"
    );
}
