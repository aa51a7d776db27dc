//! config/serial.toml (the documented example daemon config) parses into `SerialConfig`, its
//! values equal the documented defaults, and validation errors name `source.serial.<field>`.

use springride::sources::serial::{SerialConfig, SerialMode};

fn example() -> toml::Table {
    let text = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/config/serial.toml"))
        .expect("config/serial.toml readable");
    text.parse::<toml::Table>().expect("valid TOML")
}

#[test]
fn example_config_parses_and_matches_defaults() {
    let t = example();
    assert_eq!(t["source"]["kind"].as_str(), Some("serial"));
    assert_eq!(t["vehicle"]["name"].as_str(), Some("testcar"));
    assert_eq!(
        t["recorder"]["output_dir"].as_str(),
        Some("/var/lib/springride/recordings")
    );
    let serial: SerialConfig = t["source"]["serial"]
        .clone()
        .try_into()
        .expect("[source.serial] parses");
    serial.validate().expect("example is valid");
    assert_eq!(serial.mode, SerialMode::Binary);
    // The example spells out every default, so it must equal the defaults for its device.
    assert_eq!(
        serial,
        SerialConfig::new("/dev/serial/by-id/usb-springride_daq-if00")
    );
}

#[test]
fn bad_value_in_example_is_named() {
    let t = example();
    let serial = t["source"]["serial"].as_table().expect("table").clone();
    let mut bad = serial.clone();
    bad.insert("reconnect_backoff_max_ms".into(), toml::Value::Integer(10));
    let cfg: SerialConfig = toml::Value::Table(bad).try_into().expect("parses");
    let err = cfg.validate().expect_err("max < min");
    assert_eq!(err.field, "source.serial.reconnect_backoff_max_ms");
    assert!(err
        .to_string()
        .contains("source.serial.reconnect_backoff_max_ms"));
    let mut typo = serial;
    typo.insert("baudrate".into(), toml::Value::Integer(9600));
    let e = toml::Value::Table(typo)
        .try_into::<SerialConfig>()
        .expect_err("unknown field");
    assert!(e.to_string().contains("baudrate"), "{e}");
}
