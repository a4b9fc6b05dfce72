//! Render a glTF model to a PNG with the library API:
//! `cargo run --release --example render_gltf -- model.glb out.png`
//! (the model's own camera or one that frames it, the studio environment, 640×360).

fn render(model: &str, out: &str) -> specula::Result<()> {
    let prepared = specula::Prepared::new(specula::load(model)?)?;
    let image = prepared.render(&specula::RenderOptions::default())?;
    image.write(out)
}

fn main() -> std::process::ExitCode {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let [model, out] = &args[..] else {
        eprintln!("usage: render_gltf MODEL.gltf|MODEL.glb OUT.png");
        return std::process::ExitCode::from(2);
    };
    match render(model, out) {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("render_gltf: {e}");
            std::process::ExitCode::FAILURE
        }
    }
}
