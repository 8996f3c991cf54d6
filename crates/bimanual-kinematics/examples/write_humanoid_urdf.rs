//! Regenerates `assets/robots/humanoid.urdf` from the D-H table in `humanoid.rs`.
//!
//! `cargo run -p bimanual-kinematics --example write_humanoid_urdf`

fn main() -> std::io::Result<()> {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../assets/robots/humanoid.urdf");
    std::fs::write(&path, bimanual_kinematics::humanoid::urdf())?;
    println!("wrote {}", path.display());
    Ok(())
}
