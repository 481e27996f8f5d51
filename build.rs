//! Compiles the recording schemas in `schemas/` (no system protoc needed)
//! and keeps their FileDescriptorSet for the MCAP Schema records.

fn main() {
    let protos = ["schemas/grainlogic/v1/grainlogic.proto"];
    for p in &protos {
        println!("cargo:rerun-if-changed={p}");
    }
    let fds = protox::compile(protos, ["schemas"]).expect("the schemas in schemas/ compile");
    let out = std::path::PathBuf::from(std::env::var("OUT_DIR").unwrap());
    std::fs::write(out.join("descriptor_set.bin"), prost::Message::encode_to_vec(&fds)).unwrap();
    prost_build::Config::new().compile_fds(fds).expect("code generation");
}
