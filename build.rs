//! Compiles `proto/springride.proto` (the recording schema, the single source) with protox (pure
//! Rust, no `protoc`): prost-build generates the message types, this script the field-number
//! constants of the hand decoder, and the encoded FileDescriptorSet becomes the MCAP schema.

use std::fmt::Write as _;
use std::path::PathBuf;

use prost::Message as _;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    println!("cargo:rerun-if-changed=proto/springride.proto");
    let out = PathBuf::from(std::env::var("OUT_DIR")?);
    let mut compiler = protox::Compiler::new(["proto"])?;
    compiler.include_imports(true).include_source_info(true);
    compiler.open_file("springride.proto")?;
    let fds = compiler.file_descriptor_set();

    // The schema stored in recordings: without comments / source positions.
    let mut schema = fds.clone();
    for f in &mut schema.file {
        f.source_code_info = None;
    }
    std::fs::write(out.join("springride.fds.bin"), schema.encode_to_vec())?;

    // Field numbers, one module per message: `accel_sample::SEQ`, ...
    let mut consts = String::new();
    for file in &fds.file {
        for msg in &file.message_type {
            let name = msg.name();
            let mut snake = String::new();
            for (i, c) in name.chars().enumerate() {
                if c.is_ascii_uppercase() && i > 0 {
                    snake.push('_');
                }
                snake.push(c.to_ascii_lowercase());
            }
            writeln!(consts, "/// Field numbers of `{}.{name}`.", file.package())?;
            writeln!(consts, "pub mod {snake} {{")?;
            for field in &msg.field {
                writeln!(consts, "    /// Field `{}`.", field.name())?;
                writeln!(
                    consts,
                    "    pub const {}: u32 = {};",
                    field.name().to_ascii_uppercase(),
                    field.number()
                )?;
            }
            writeln!(consts, "}}")?;
        }
    }
    std::fs::write(out.join("springride_fields.rs"), consts)?;

    prost_build::Config::new()
        .enable_type_names()
        .compile_fds(fds)?;
    Ok(())
}
