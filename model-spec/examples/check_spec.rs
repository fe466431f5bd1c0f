//! Loads a spec and prints its diagnostics, or writes it back with `to_toml`:
//! `cargo run -p model-spec --example check_spec -- <spec.toml> [--write]`.

fn main() {
    let mut args = std::env::args().skip(1);
    let Some(path) = args.next() else {
        eprintln!("usage: check_spec <spec.toml> [--write]");
        std::process::exit(2);
    };
    let write = args.next().as_deref() == Some("--write");
    match model_spec::load(std::path::Path::new(&path)) {
        Ok(l) if write => print!("{}", model_spec::to_toml(&l)),
        Ok(l) => println!(
            "{}: ok ({} bodies, {} joints, {} closures)",
            l.source,
            l.bodies.len(),
            l.joints.len(),
            l.closures.len()
        ),
        Err(e) => {
            eprintln!("{}", e.render());
            std::process::exit(1);
        }
    }
}
