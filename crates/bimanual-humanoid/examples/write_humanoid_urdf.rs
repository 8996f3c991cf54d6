//! Regenerates the humanoid's URDF from the D-H table in `src/model.rs`: the crate's compiled-in
//! copy `data/humanoid.urdf` and the user-facing copy `assets/robots/humanoid.urdf` at the
//! repository root (when run from the repository).
//!
//! `cargo run -p bimanual-humanoid --example write_humanoid_urdf`

use std::path::Path;

fn main() -> std::io::Result<()> {
    let text = bimanual_humanoid::urdf();
    let crate_dir = Path::new(env!("CARGO_MANIFEST_DIR"));
    let mut targets = vec![crate_dir.join("data/humanoid.urdf")];
    let root_assets = crate_dir
        .ancestors()
        .nth(2)
        .expect("crates/<name> sits two levels below the root")
        .join("assets/robots");
    if root_assets.is_dir() {
        targets.push(root_assets.join("humanoid.urdf"));
    }
    for path in targets {
        std::fs::write(&path, &text)?;
        println!("wrote {}", path.display());
    }
    Ok(())
}
