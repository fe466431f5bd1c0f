//! `knee-rehab`: the controller's command line.
fn main() {
    println!("knee-rehab: the controller runtime is not built yet");
}
